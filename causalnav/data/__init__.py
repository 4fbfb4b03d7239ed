"""Data: what comes in, validated once.

Bundles (read from a folder or .zip, validated listing every problem, written), ROS occupancy
maps, the simulator that makes a simulated bundle, and recordings/ (ROS bags and tracker
tables imported into bundles, docs/recordings.md). Imports only the ground floor
(exceptions, _random, _params, _io, geometry, vocabulary); everything above trusts a Bundle.
"""

from __future__ import annotations
