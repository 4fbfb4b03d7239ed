"""What the recordings tests share: the bag writer of causalnav.data.recordings.writer
(rosbags' own writers) under short names."""

from __future__ import annotations

from causalnav.data.recordings.writer import (  # noqa: F401
    BASE_S,
    FORMATS,
    ODOM,
    SPACING_S,
    bag_path,
    messages_for,
    ratings_frame,
    window_messages,
    write_bag,
)
from causalnav.data.recordings.writer import SAMPLE_MAPPING as MAPPING  # noqa: F401
