"""Procedural warehouse scenes and the free-space field."""

from __future__ import annotations

import math
import weakref

import numpy as np

from ..._random import RandomState, check_random_state
from ...exceptions import ConfigError
from ..maps import OccupancyMap
from .config import SimulatorConfig

__all__ = [
    "generate_warehouse",
]


def generate_warehouse(
    random_state: RandomState = None, config: SimulatorConfig | None = None
) -> OccupancyMap:
    """A procedurally generated warehouse occupancy map.

    Shelf blocks (``shelf_length_m`` x ``shelf_width_m``, about 21.5 m x 5 m) in
    ``shelf_rows`` rows separated by ``aisle_width_m`` aisles and ``shelf_columns`` columns
    separated by a cross aisle; open margins; a few square posts and wall stubs in the open
    areas; outer walls. Like the SEAN warehouse map, but smaller and varied by the seed.

    Parameters
    ----------
    random_state : int, Generator or None
    config : SimulatorConfig, optional

    Returns
    -------
    OccupancyMap
        Resolution ``config.map_resolution_m``, origin chosen so the warehouse is centred
        on (0, 0); yaw 0.
    """
    cfg = config or SimulatorConfig()
    rng = check_random_state(random_state)
    res = cfg.map_resolution_m
    n_rows = int(rng.integers(cfg.shelf_rows[0], cfg.shelf_rows[1] + 1))
    n_cols = int(rng.integers(cfg.shelf_columns[0], cfg.shelf_columns[1] + 1))
    length = rng.uniform(*cfg.shelf_length_m)
    width = rng.uniform(*cfg.shelf_width_m)
    aisle = rng.uniform(*cfg.aisle_width_m)
    cross = rng.uniform(*cfg.cross_aisle_m)
    ml, mr, mb, mt = rng.uniform(*cfg.margin_m, size=4)
    wall = cfg.wall_thickness_m
    size_x = wall + ml + n_cols * length + (n_cols - 1) * cross + mr + wall
    size_y = wall + mb + n_rows * width + (n_rows - 1) * aisle + mt + wall
    nx, ny = int(math.ceil(size_x / res)), int(math.ceil(size_y / res))
    occ = np.zeros((ny, nx), dtype=bool)  # row 0 = bottom while drawing; flipped at the end

    def fill(x0: float, y0: float, x1: float, y1: float) -> None:
        c0, c1 = max(int(math.floor(x0 / res)), 0), min(int(math.ceil(x1 / res)), nx)
        r0, r1 = max(int(math.floor(y0 / res)), 0), min(int(math.ceil(y1 / res)), ny)
        occ[r0:r1, c0:c1] = True

    fill(0, 0, size_x, wall)
    fill(0, size_y - wall, size_x, size_y)
    fill(0, 0, wall, size_y)
    fill(size_x - wall, 0, size_x, size_y)
    shelves = []
    for c in range(n_cols):
        x0 = wall + ml + c * (length + cross)
        for r in range(n_rows):
            y0 = wall + mb + r * (width + aisle)
            shelves.append((x0, y0, x0 + length, y0 + width))
            fill(x0, y0, x0 + length, y0 + width)
    # Wall stubs: from the left or right outer wall toward the shelves, level with a shelf
    # row (as in the SEAN map), leaving a passage of at least 2 m before the shelves.
    for _ in range(int(rng.integers(cfg.n_wall_stubs[0], cfg.n_wall_stubs[1] + 1))):
        x0s, y0s, x1s, y1s = shelves[int(rng.integers(len(shelves)))]
        y = (y0s + y1s) / 2 + rng.uniform(-1.0, 1.0)
        if rng.random() < 0.5:
            stub = min(rng.uniform(3.0, 7.0), ml - 2.0)
            if stub > 1.0:
                fill(wall, y - wall / 2, wall + stub, y + wall / 2)
        else:
            stub = min(rng.uniform(3.0, 7.0), mr - 2.0)
            if stub > 1.0:
                fill(size_x - wall - stub, y - wall / 2, size_x - wall, y + wall / 2)
    # Posts in the open areas, at least 1.5 m from shelves and walls so aisles stay open.
    n_posts = int(rng.integers(cfg.n_posts[0], cfg.n_posts[1] + 1))
    placed = 0
    for _ in range(50 * max(n_posts, 1)):
        if placed >= n_posts:
            break
        px, py = (
            rng.uniform(wall + 1.5, size_x - wall - 1.5),
            rng.uniform(wall + 1.5, size_y - wall - 1.5),
        )
        if any(x0 - 1.5 < px < x1 + 1.5 and y0 - 1.5 < py < y1 + 1.5 for x0, y0, x1, y1 in shelves):
            continue
        h = cfg.post_size_m / 2
        fill(px - h, py - h, px + h, py + h)
        placed += 1
    origin = (-round(nx / 2) * res, -round(ny / 2) * res, 0.0)
    return OccupancyMap.from_occupancy(occ[::-1], res, origin)


class _Field:
    """Clearance (distance to the nearest occupied cell centre, metres) and its gradient.

    Built from an :class:`OccupancyMap`'s ``occupied`` cells; lookups go through the map's
    own ``world_to_cell`` so there is one definition of where a point falls.
    """

    def __init__(self, occupancy_map: OccupancyMap):
        from scipy.ndimage import distance_transform_edt

        self.map = occupancy_map
        occupied = np.asarray(occupancy_map.occupied)
        if occupied.any():
            clearance = distance_transform_edt(~occupied) * occupancy_map.resolution
        else:
            clearance = np.full(occupied.shape, np.inf)
        self.clearance = clearance
        finite = np.where(np.isfinite(clearance), clearance, 0.0)
        # Rows run downward (row 0 = top), so +y is -row.
        d_row, d_col = np.gradient(finite, occupancy_map.resolution)
        norm = np.hypot(d_row, d_col)
        norm[norm == 0] = 1.0
        self.normal_x, self.normal_y = d_col / norm, -d_row / norm
        yaw = occupancy_map.origin[2]
        if yaw != 0.0:  # gradients live in the grid frame; rotate them into the world
            c, s = math.cos(yaw), math.sin(yaw)
            self.normal_x, self.normal_y = (
                c * self.normal_x - s * self.normal_y,
                s * self.normal_x + c * self.normal_y,
            )

    def _cells(self, x, y):
        row, col = self.map.world_to_cell(x, y)
        row, col = np.asarray(row), np.asarray(col)
        h, w = self.clearance.shape
        inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
        return np.clip(row, 0, h - 1), np.clip(col, 0, w - 1), inside

    def clearance_at(self, x, y, outside: float = 0.0) -> np.ndarray:
        """Clearance at world points (broadcast shape); ``outside`` beyond the grid."""
        row, col, inside = self._cells(x, y)
        return np.where(inside, self.clearance[row, col], outside)

    def normal_at(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Unit vector pointing away from the nearest obstacle (zero outside the grid)."""
        row, col, inside = self._cells(x, y)
        return (
            np.where(inside, self.normal_x[row, col], 0.0),
            np.where(inside, self.normal_y[row, col], 0.0),
        )


_FIELD_CACHE: weakref.WeakKeyDictionary[OccupancyMap, _Field] = weakref.WeakKeyDictionary()


def _field(occupancy_map: OccupancyMap) -> _Field:
    """The (cached) clearance field of a map; maps are immutable, so caching is safe."""
    f = _FIELD_CACHE.get(occupancy_map)
    if f is None:
        f = _FIELD_CACHE[occupancy_map] = _Field(occupancy_map)
    return f


# =========================================================================================
# Per-sample draws (all randomness of an episode happens here, from the sample's stream)
# =========================================================================================


def _segments_clear(fld: _Field, x0, y0, x1, y1, clearance: float, step: float = 0.1) -> np.ndarray:
    """Which straight segments (x0, y0) -> (x1, y1) keep ``clearance`` all along.

    Arrays of shape (m,) broadcast together; returns bool (m,). One map lookup for all.
    """
    x0, y0, x1, y1 = np.broadcast_arrays(
        *(np.atleast_1d(np.asarray(v, dtype=float)) for v in (x0, y0, x1, y1))
    )
    if x0.size == 0:
        return np.zeros(0, dtype=bool)
    n = max(int(np.max(np.hypot(x1 - x0, y1 - y0)) / step), 1) + 1
    s = np.linspace(0.0, 1.0, n)
    px = x0[:, None] + s * (x1 - x0)[:, None]
    py = y0[:, None] + s * (y1 - y0)[:, None]
    return np.all(fld.clearance_at(px, py) >= clearance, axis=1)


def _free_point(rng: np.random.Generator, fld: _Field, clearance: float) -> tuple[float, float]:
    xmin, xmax, ymin, ymax = fld.map.extent
    for _ in range(200):  # a batch of candidates per round keeps this cheap
        xs, ys = rng.uniform(xmin, xmax, 32), rng.uniform(ymin, ymax, 32)
        ok = np.flatnonzero(fld.clearance_at(xs, ys) >= clearance)
        if ok.size:
            return float(xs[ok[0]]), float(ys[ok[0]])
    raise ConfigError(
        f"the map has no free point with {clearance} m clearance; use a larger "
        f"map or smaller clearances."
    )


def _free_ray_length(fld: _Field, x, y, angles, max_len: float, clearance: float):
    """For each angle, how far one can walk from (x, y) keeping ``clearance``, metres."""
    steps = np.arange(1, int(max_len / 0.2) + 1) * 0.2
    px = x + np.cos(angles)[:, None] * steps
    py = y + np.sin(angles)[:, None] * steps
    blocked = fld.clearance_at(px, py) < clearance
    first = np.where(blocked.any(axis=1), blocked.argmax(axis=1), steps.size)
    return np.where(first > 0, steps[np.maximum(first - 1, 0)], 0.0)


def _gate(rng: np.random.Generator, n: int, dt: float) -> np.ndarray:
    """Speed multiplier for 'hesitate': stop-and-go pulses or a uniformly slow crawl."""
    if rng.random() < 0.6:
        gate = np.empty(n)
        go = rng.random() < 0.5
        k = 0
        while k < n:
            dur = rng.uniform(0.8, 2.0) if go else rng.uniform(0.6, 1.8)
            m = max(int(round(dur / dt)), 1)
            gate[k : k + m] = 1.0 if go else 0.0
            k += m
            go = not go
        return gate
    return np.full(n, rng.uniform(0.15, 0.45))
