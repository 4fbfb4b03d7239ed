"""ROS occupancy maps (map_server convention).

A map is a ``map.yaml`` (``image``, ``resolution``, ``origin``, ``negate``,
``occupied_thresh``, ``free_thresh``, optional ``mode``) next to a PGM/PNG image, read
exactly as ROS map_server reads it: the image's first row is the top of the map (largest y),
``origin`` is the world pose of the lower-left pixel, and a pixel's occupancy probability is
``p = (255 - v) / 255`` (or ``v / 255`` when ``negate``), occupied when ``p > occupied_thresh``,
free when ``p < free_thresh``, unknown otherwise ("trinary" mode).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["OccupancyMap", "read_map", "write_map", "OCCUPIED", "FREE", "UNKNOWN"]

OCCUPIED, FREE, UNKNOWN = 100, 0, -1


@dataclass(frozen=True, eq=False)
class OccupancyMap:
    """An occupancy grid in world coordinates.

    Attributes
    ----------
    image : ndarray of shape (H, W), uint8
        Grey pixel values as stored in the image file (row 0 = top of the map).
    resolution : float
        Metres per pixel.
    origin : tuple of 3 floats
        World pose (x, y, yaw) of the lower-left pixel, metres / radians.
    negate, occupied_thresh, free_thresh, mode :
        As in ROS map_server.
    image_name : str
        File name of the image, relative to the yaml.
    """

    image: np.ndarray
    resolution: float
    origin: tuple[float, float, float]
    negate: bool = False
    occupied_thresh: float = 0.65
    free_thresh: float = 0.196
    mode: str = "trinary"
    image_name: str = "map.png"
