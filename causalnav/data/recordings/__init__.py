"""Recordings in: ROS bags and tracker tables become dataset bundles.

ROS 1 ``.bag`` and ROS 2 bags (sqlite3 and MCAP) are read with rosbags (pure Python, no ROS
install); the ``people_msgs`` and ``pedsim_msgs`` definitions ship in ``msgs/``. A mapping
file says where each bundle column comes from, a ratings sheet lists the rated windows;
every window is resampled onto the bundle's grid and the result validated by
:func:`~causalnav.data.bundle.bundle_from_frames`. ``docs/recordings.md`` is the guide.

Modules, bottom up: types (message definitions) < tracks (resampling, headings) < tf
(transform chains) < messages (what each message type gives) < mapping < ratings < run <
bags (opening) < stream (one pass over a bag), table (tracker tables) < windows <
listing (``--list``), importer (import_bags, import_table, read_run).
"""

from __future__ import annotations

from .importer import complete_run, complete_stretches, import_bags, import_table, read_run
from .listing import BagListing, TopicSummary, list_topics
from .mapping import PoseSource, RecordingMapping, parse_mapping
from .ratings import Rating, read_ratings
from .types import shipped_definitions, typestore

__all__ = [
    "import_bags",
    "import_table",
    "read_run",
    "complete_run",
    "complete_stretches",
    "list_topics",
    "BagListing",
    "TopicSummary",
    "parse_mapping",
    "RecordingMapping",
    "PoseSource",
    "read_ratings",
    "Rating",
    "shipped_definitions",
    "typestore",
]
