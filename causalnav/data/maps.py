"""ROS occupancy maps (map_server convention).

A map is a ``map.yaml`` (``image``, ``resolution``, ``origin``, ``negate``,
``occupied_thresh``, ``free_thresh``, optional ``mode``) next to a PGM/PNG image, read
exactly as ROS map_server reads it: the image's first row is the top of the map (largest y),
``origin`` is the world pose of the lower-left pixel, and a pixel's occupancy probability is
``p = (255 - v) / 255`` (or ``v / 255`` when ``negate``), occupied when ``p > occupied_thresh``,
free when ``p < free_thresh``, unknown otherwise ("trinary" mode).

The reference is ROS 1 ``map_server/src/image_loader.cpp``; its quirks are reproduced on
purpose (see :meth:`OccupancyMap.occupancy`) so a map looks here as it looks in ROS. The
one deliberate difference: palette ("P") images are read by their palette colours, where
SDL hands map_server the palette indices; both agree for the usual grey-ramp palette.
"""

from __future__ import annotations

import io
import math
import posixpath
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeGuard

import numpy as np

from .._io import write_bytes_atomic
from .._validation import check_choice, check_interval
from ..exceptions import BundleError, ConfigError, Problem
from .limits import limit_problem, load_yaml, over

__all__ = [
    "OccupancyMap",
    "read_map",
    "read_map_from_bytes",
    "write_map",
    "from_occupancy",
    "OCCUPIED",
    "FREE",
    "UNKNOWN",
    "MAP_MODES",
]


OCCUPIED, FREE, UNKNOWN = 100, 0, -1
MAP_MODES = ("trinary", "scale", "raw")

# The grey values ROS map_saver writes; from_occupancy uses them so a map it builds opens
# in ROS tools unchanged (205 is "unknown" for the thresholds below).
_SAVER_OCCUPIED, _SAVER_FREE, _SAVER_UNKNOWN = 0, 254, 205
_SAVER_OCCUPIED_THRESH, _SAVER_FREE_THRESH = 0.65, 0.196

#: Something that returns an image's bytes given its name as written in the yaml, or
#: ``None`` when there is no such file. A mapping of names to bytes also works.
ImageLookup = Callable[[str], bytes | None] | Mapping[str, bytes]


@dataclass(frozen=True, eq=False)
class OccupancyMap:
    """An occupancy grid in world coordinates.

    Attributes
    ----------
    image : ndarray of shape (H, W) or (H, W, C), uint8, C in {2, 3, 4}
        Pixel values as stored in the image file (row 0 = top of the map): grey, grey+alpha,
        RGB or RGBA. Read-only.
    resolution : float
        Metres per pixel.
    origin : tuple of 3 floats
        World pose (x, y, yaw) of the lower-left pixel's lower-left corner, metres / radians.
        The grid is rotated by ``yaw`` about that corner (as ``nav_msgs/OccupancyGrid``
        defines it; many ROS consumers ignore yaw, which only matters when it is non-zero).
    negate : bool
    occupied_thresh, free_thresh : float in [0, 1]
    mode : {"trinary", "scale", "raw"}
        As in ROS map_server.
    image_name : str
        File name of the image, relative to the yaml. Not part of :meth:`equals`.
    """

    image: np.ndarray
    resolution: float
    origin: tuple[float, ...]  # (x, y, yaw); __post_init__ pads an (x, y) with yaw 0
    negate: bool = False
    occupied_thresh: float = 0.65
    free_thresh: float = 0.196
    mode: str = "trinary"
    image_name: str = "map.png"
    _occupancy: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        image = np.asarray(self.image)
        if image.ndim == 3 and image.shape[2] == 1:
            image = image[:, :, 0]
        if (
            image.dtype != np.uint8
            or image.ndim not in (2, 3)
            or (image.ndim == 3 and image.shape[2] not in (2, 3, 4))
            or image.size == 0
        ):
            raise ConfigError(
                f"OccupancyMap.image must be a non-empty uint8 array of shape (H, W) or "
                f"(H, W, 2|3|4); got dtype {image.dtype} and shape {image.shape}."
            )
        check_interval("resolution", self.resolution, low=0, hint="metres per pixel")
        origin = tuple(float(v) for v in self.origin)
        if len(origin) == 2:
            origin = origin + (0.0,)
        if len(origin) != 3 or not all(math.isfinite(v) for v in origin):
            raise ConfigError(
                f"OccupancyMap.origin must be finite (x, y, yaw); got {self.origin!r}."
            )
        check_choice("mode", self.mode, MAP_MODES)
        for name in ("occupied_thresh", "free_thresh"):
            check_interval(name, getattr(self, name), 0, 1, closed="both")
        image = np.array(image, copy=True)  # never alias (and freeze) the caller's array
        image.setflags(write=False)
        # A frozen dataclass: normalised values go in through object.__setattr__.
        object.__setattr__(self, "image", image)
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "resolution", float(self.resolution))
        object.__setattr__(self, "negate", bool(self.negate))
        object.__setattr__(self, "occupied_thresh", float(self.occupied_thresh))
        object.__setattr__(self, "free_thresh", float(self.free_thresh))
        occ = _occupancy_from_pixels(
            image, self.negate, self.occupied_thresh, self.free_thresh, self.mode
        )
        occ.setflags(write=False)
        object.__setattr__(self, "_occupancy", occ)

    def __repr__(self) -> str:  # the default would print the whole image
        h, w = self.shape
        return (
            f"OccupancyMap({w}x{h} px, resolution={self.resolution:g} m/px, "
            f"origin={self.origin}, extent={tuple(round(v, 6) for v in self.extent)}, "
            f"mode={self.mode!r}, image_name={self.image_name!r})"
        )

    # -- grid ----------------------------------------------------------------------------
    @property
    def occupancy(self) -> np.ndarray:
        """ndarray of shape (H, W), int8: 100 occupied, 0 free, -1 unknown; row 0 = top.

        Computed as ROS 1 map_server does: the grey value is the mean over the channels
        (in trinary mode the alpha channel is averaged in too, and a grey+alpha image counts
        as RGBA, as SDL expands it), ``p = (255 - v) / 255`` or ``v / 255`` when ``negate``.
        In "scale" mode cells between the thresholds get ``1 + 98 * (p - free) / (occ -
        free)`` truncated, or -1 when the last channel is 0 (for RGB that is blue, a
        map_server quirk kept on purpose). In "raw" mode the cell is the (negated) grey value
        truncated to a byte and stored as int8, as ROS does.
        """
        return self._occupancy

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W): rows and columns of the grid."""
        return (int(self.image.shape[0]), int(self.image.shape[1]))

    @property
    def occupied(self) -> np.ndarray:
        """ndarray of shape (H, W), bool: the cells :meth:`is_occupied` reports True for."""
        if self.mode == "raw":
            # Raw values are meant as 0..100 occupancy percentages (negative = unknown).
            return (self._occupancy >= 0) & (self._occupancy > self.occupied_thresh * 100)
        return self._occupancy == OCCUPIED

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) in metres: the world bounding box of the grid.

        With ``yaw = 0`` this is ``(ox, ox + W * res, oy, oy + H * res)``, the ``extent``
        matplotlib's ``imshow`` and plotly images expect for ``image`` with row 0 on top.
        """
        h, w = self.shape
        ox, oy, yaw = self.origin
        wx, hy = w * self.resolution, h * self.resolution
        if yaw == 0.0:
            return (ox, ox + wx, oy, oy + hy)
        c, s = math.cos(yaw), math.sin(yaw)
        xs = [ox + c * u - s * v for u, v in ((0, 0), (wx, 0), (0, hy), (wx, hy))]
        ys = [oy + s * u + c * v for u, v in ((0, 0), (wx, 0), (0, hy), (wx, hy))]
        return (min(xs), max(xs), min(ys), max(ys))

    # -- lookups -------------------------------------------------------------------------
    def world_to_cell(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Grid cell (row, col) holding world point(s) (x, y).

        Parameters
        ----------
        x, y : float or array_like, metres
            Broadcast against each other.

        Returns
        -------
        row, col : ndarray of int (broadcast shape), or numpy ints for scalar input
            ``row`` counts from the top of the image. Points outside the map give indices
            outside ``[0, H) x [0, W)`` (possibly negative); non-finite points give -1, -1.
        """
        x, y = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
        ox, oy, yaw = self.origin
        dx, dy = x - ox, y - oy
        if yaw != 0.0:
            c, s = math.cos(yaw), math.sin(yaw)
            dx, dy = c * dx + s * dy, -s * dx + c * dy
        finite = np.isfinite(dx) & np.isfinite(dy)
        # floor, not truncation: points just left of / below the origin are outside (-1).
        u = np.floor(np.where(finite, dx, 0.0) / self.resolution)
        v = np.floor(np.where(finite, dy, 0.0) / self.resolution)
        big = float(2**62)  # keep the int cast defined for absurdly far points
        col = np.clip(u, -big, big).astype(np.int64)
        row = (self.shape[0] - 1) - np.clip(v, -big, big).astype(np.int64)
        col = np.where(finite, col, -1)
        row = np.where(finite, row, -1)
        return row[()], col[()]

    def contains(self, x, y) -> np.ndarray:
        """bool array (broadcast shape): which world points fall on the grid."""
        row, col = self.world_to_cell(x, y)
        h, w = self.shape
        return ((row >= 0) & (row < h) & (col >= 0) & (col < w))[()]

    def is_occupied(self, x, y) -> np.ndarray:
        """bool array (broadcast shape): which world points (metres) lie in occupied cells.

        Points outside the map, and non-finite points, are not occupied.
        """
        row, col = self.world_to_cell(x, y)
        row, col = np.asarray(row), np.asarray(col)
        h, w = self.shape
        inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
        out = np.zeros(row.shape, dtype=bool)
        out[inside] = self.occupied[row[inside], col[inside]]
        return out[()]

    # -- comparison / construction -------------------------------------------------------
    def equals(self, other: object) -> bool:
        """True when ``other`` is a map with the same pixels and parameters.

        ``image_name`` is ignored: it is where the pixels were stored, not what they are.
        """
        return (
            isinstance(other, OccupancyMap)
            and self.image.shape == other.image.shape
            and np.array_equal(self.image, other.image)
            and self.resolution == other.resolution
            and self.origin == other.origin
            and self.negate == other.negate
            and self.occupied_thresh == other.occupied_thresh
            and self.free_thresh == other.free_thresh
            and self.mode == other.mode
        )

    @classmethod
    def from_occupancy(
        cls, grid, resolution: float, origin: tuple[float, float] | tuple[float, float, float]
    ) -> OccupancyMap:
        """Build a map from an occupancy grid (row 0 = top, i.e. largest y).

        Parameters
        ----------
        grid : array_like of shape (H, W), bool or int
            ``True`` / 100 occupied, ``False`` / 0 free, -1 unknown.
        resolution : float
            Metres per cell.
        origin : (x, y) or (x, y, yaw)
            World pose of the lower-left corner of the grid, metres / radians.

        Returns
        -------
        OccupancyMap
            Stored as ROS map_saver stores maps (grey 0 occupied, 254 free, 205 unknown;
            thresholds 0.65 / 0.196), so ``occupancy`` gives the grid back exactly.
        """
        g = np.asarray(grid)
        if g.ndim != 2 or g.size == 0:
            raise ConfigError(f"from_occupancy needs a non-empty 2-D grid; got shape {g.shape}.")
        if g.dtype == bool:
            image = np.where(g, _SAVER_OCCUPIED, _SAVER_FREE).astype(np.uint8)
        else:
            if not np.issubdtype(g.dtype, np.integer):
                raise ConfigError(
                    f"from_occupancy needs a bool grid or ints 100/0/-1; got dtype {g.dtype}."
                )
            bad = ~np.isin(g, (OCCUPIED, FREE, UNKNOWN))
            if bad.any():
                vals = np.unique(g[bad])[:5].tolist()
                raise ConfigError(
                    f"from_occupancy accepts only 100 (occupied), 0 (free) and "
                    f"-1 (unknown); got {vals}."
                )
            image = np.full(g.shape, _SAVER_UNKNOWN, dtype=np.uint8)
            image[g == OCCUPIED] = _SAVER_OCCUPIED
            image[g == FREE] = _SAVER_FREE
        return cls(
            image=image,
            resolution=float(resolution),
            origin=tuple(origin),
            negate=False,
            occupied_thresh=_SAVER_OCCUPIED_THRESH,
            free_thresh=_SAVER_FREE_THRESH,
            mode="trinary",
            image_name="map.png",
        )


from_occupancy = OccupancyMap.from_occupancy


def _occupancy_from_pixels(
    image: np.ndarray, negate: bool, occ_th: float, free_th: float, mode: str
) -> np.ndarray:
    """map_server's per-pixel loop, vectorised; same float operations in the same order."""
    if image.ndim == 2:
        chans = image[:, :, None]
    elif image.shape[2] == 2:  # SDL_image expands grey+alpha PNGs to RGBA
        chans = image[:, :, [0, 0, 0, 1]]
    else:
        chans = image
    n = chans.shape[2]
    has_alpha = n == 4
    avg_n = n if (mode == "trinary" or not has_alpha) else n - 1
    color_sum = chans[:, :, :avg_n].astype(np.int64).sum(axis=2)
    color_avg = color_sum / float(avg_n)
    alpha = np.ones(color_sum.shape, np.int64) if n == 1 else chans[:, :, n - 1].astype(np.int64)
    if negate:
        color_avg = 255 - color_avg
    if mode == "raw":
        return color_avg.astype(np.uint8).view(np.int8)
    occ = (255 - color_avg) / 255.0
    out = np.full(occ.shape, UNKNOWN, dtype=np.int8)
    between = ~((occ > occ_th) | (occ < free_th))
    if mode == "scale":
        ratio = (occ - free_th) / (occ_th - free_th) if occ_th != free_th else np.zeros_like(occ)
        scaled = 1 + 98 * ratio
        scaled = np.where(between, scaled, 0).astype(np.uint8).view(np.int8)
        out = np.where(between & (alpha >= 1), scaled, out).astype(np.int8)
    out[occ < free_th] = FREE
    out[occ > occ_th] = OCCUPIED
    return out


# -- reading ---------------------------------------------------------------------------

_REQUIRED_KEYS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")


def _is_number(v: object) -> TypeGuard[float]:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _decode_image(data: bytes, label: str) -> tuple[np.ndarray | None, Problem | None]:
    from PIL import Image, UnidentifiedImageError

    im: Image.Image  # convert() below gives a plain Image, not the file's
    try:
        with Image.open(io.BytesIO(data)) as im:
            # the header gives the size: refuse before decoding (a tiny PNG can hold
            # gigapixels of one colour)
            if over("map_pixels", im.width * im.height):
                return None, limit_problem(
                    "map_pixels",
                    im.width * im.height,
                    f"the map image ({im.width} x {im.height})",
                    file=label,
                )
            im.load()
            mode = im.mode
            if mode == "P":
                im = im.convert("RGBA" if "transparency" in im.info else "RGB")
            elif mode == "PA":
                im = im.convert("RGBA")
            elif mode == "1":
                im = im.convert("L")
            elif mode.startswith("I"):
                # 16-bit grey: SDL_image strips PNGs to 8 bits, keeping the high byte.
                arr = np.asarray(im).astype(np.int64)
                return (np.clip(arr >> 8, 0, 255).astype(np.uint8), None)
            elif mode not in ("L", "LA", "RGB", "RGBA"):
                im = im.convert("RGB")
            return np.asarray(im, dtype=np.uint8), None
    except ConfigError:  # a limit set to nonsense: say so, not "cannot read the image"
        raise
    except UnidentifiedImageError:
        return None, Problem(
            "cannot read the map image: not an image format Pillow "
            "recognises. Expected a PGM or PNG image as ROS map_server "
            "reads.",
            file=label,
        )
    except (OSError, SyntaxError, ValueError, Image.DecompressionBombError) as exc:
        return None, Problem(
            f"cannot read the map image: {exc}. Expected a PGM or PNG image "
            f"as ROS map_server reads.",
            file=label,
        )


def read_map_from_bytes(
    yaml_bytes: bytes, image_bytes_lookup: ImageLookup, name: str = "map.yaml"
) -> OccupancyMap:
    """Read a ROS map from its yaml text and a way to fetch its image (e.g. zip members).

    Parameters
    ----------
    yaml_bytes : bytes or str
        Contents of the map yaml.
    image_bytes_lookup : callable or mapping
        ``lookup(image)`` -> bytes (or ``None`` when missing), called with the ``image``
        value exactly as written in the yaml; or a mapping from that value to bytes.
    name : str
        Label of the yaml in messages (e.g. ``"maps/warehouse/map.yaml"``). Image problems
        are reported against the image path next to it.

    Returns
    -------
    OccupancyMap

    Raises
    ------
    BundleError
        Listing every problem: unparsable yaml, missing keys (``image``, ``resolution``,
        ``origin``, ``negate``, ``occupied_thresh``, ``free_thresh`` are required, as in
        map_server), wrong types or ranges, missing or unreadable image.
    """
    import yaml

    problems: list[Problem] = []
    try:
        text = yaml_bytes.decode("utf-8-sig") if isinstance(yaml_bytes, bytes) else yaml_bytes
        doc = load_yaml(text, name)
    except (UnicodeDecodeError, yaml.YAMLError) as exc:
        msg = yaml_error_text(exc) if isinstance(exc, yaml.YAMLError) else str(exc)
        raise BundleError([Problem(f"not valid YAML: {msg}", file=name)], source=name) from None
    if not isinstance(doc, dict):
        raise BundleError(
            [
                Problem(
                    f"expected a YAML mapping with keys {list(_REQUIRED_KEYS)}; "
                    f"got {type(doc).__name__}.",
                    file=name,
                )
            ],
            source=name,
        )

    for key in _REQUIRED_KEYS:
        if key not in doc:
            problems.append(
                Problem(
                    f"missing key '{key}' (map_server requires {', '.join(_REQUIRED_KEYS)}).",
                    file=name,
                )
            )
    image_name = doc.get("image")
    if "image" in doc and not (isinstance(image_name, str) and image_name.strip()):
        problems.append(Problem(f"'image' must be a file name; got {image_name!r}.", file=name))
        image_name = None
    res = doc.get("resolution")
    if "resolution" in doc and not (_is_number(res) and math.isfinite(res) and res > 0):
        problems.append(
            Problem(
                f"'resolution' must be a positive number (metres per pixel); got {res!r}.",
                file=name,
            )
        )
    origin = doc.get("origin")
    if "origin" in doc and not (
        isinstance(origin, list)
        and len(origin) == 3
        and all(_is_number(v) and math.isfinite(v) for v in origin)
    ):
        problems.append(
            Problem(f"'origin' must be [x, y, yaw] (metres, radians); got {origin!r}.", file=name)
        )
    negate = doc.get("negate")
    if "negate" in doc and not (isinstance(negate, bool) or negate in (0, 1)):
        problems.append(Problem(f"'negate' must be 0 or 1; got {negate!r}.", file=name))
    for key in ("occupied_thresh", "free_thresh"):
        v = doc.get(key)
        if key in doc and not (_is_number(v) and 0.0 <= v <= 1.0):
            problems.append(Problem(f"'{key}' must be a number in [0, 1]; got {v!r}.", file=name))
    mode = doc.get("mode", "trinary")
    if mode not in MAP_MODES:
        problems.append(
            Problem(f"'mode' must be one of {', '.join(MAP_MODES)}; got {mode!r}.", file=name)
        )

    image = None
    if isinstance(image_name, str) and image_name.strip():
        label = _image_label(name, image_name)
        try:
            if callable(image_bytes_lookup):
                data = image_bytes_lookup(image_name)
            else:
                data = image_bytes_lookup.get(image_name)
        except OSError as exc:
            data = None
            problems.append(Problem(f"cannot read the map image: {exc}.", file=label))
        else:
            if data is None:
                problems.append(
                    Problem(
                        f"the map image '{image_name}' named in the yaml was "
                        f"not found (it is looked up relative to the yaml).",
                        file=label,
                    )
                )
            else:
                image, problem = _decode_image(data, label)
                if problem is not None:
                    problems.append(problem)
    if problems:
        raise BundleError(problems, source=name)
    # no problem: every required key is there and valid, and the image was decoded
    assert image is not None and isinstance(image_name, str)
    return OccupancyMap(
        image=image,
        resolution=float(doc["resolution"]),
        origin=tuple(doc["origin"]),
        negate=bool(negate),
        occupied_thresh=float(doc["occupied_thresh"]),
        free_thresh=float(doc["free_thresh"]),
        mode=mode,
        image_name=image_name,
    )


def yaml_error_text(exc: Exception) -> str:
    """A one-line description of a PyYAML error: where (line, column) and what."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or str(exc)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    context = getattr(exc, "context", None)
    return where + problem + (f" ({context})" if context else "")


def _image_label(yaml_name: str, image_name: str) -> str:
    if image_name.startswith("/"):
        return image_name
    parent = yaml_name.rsplit("/", 1)[0] + "/" if "/" in yaml_name else ""
    return posixpath.normpath(parent + image_name)


def read_map(yaml_path: str | Path) -> OccupancyMap:
    """Read a ROS map (``map.yaml`` + image) from disk, as ROS map_server does.

    Parameters
    ----------
    yaml_path : str or Path
        The map's yaml. A relative ``image`` is looked up next to it.

    Returns
    -------
    OccupancyMap

    Raises
    ------
    BundleError
        When the yaml or its image is missing, unreadable or invalid (every problem listed).
    """
    yaml_path = Path(yaml_path)
    try:
        if over("yaml_bytes", yaml_path.stat().st_size):
            raise BundleError(
                [
                    limit_problem(
                        "yaml_bytes", yaml_path.stat().st_size, "the map yaml", file=str(yaml_path)
                    )
                ],
                source=str(yaml_path),
            )
        yaml_bytes = yaml_path.read_bytes()
    except OSError as exc:
        raise BundleError(
            [Problem(f"cannot read the map yaml: {exc.strerror or exc}.", file=str(yaml_path))],
            source=str(yaml_path),
        ) from None

    def lookup(image_name: str) -> bytes | None:
        path = Path(image_name)
        path = path if path.is_absolute() else yaml_path.parent / path
        if not path.is_file():
            return None
        if over("file_bytes", path.stat().st_size):
            raise OSError(
                limit_problem("file_bytes", path.stat().st_size, "the map image file").message
            )
        return path.read_bytes()

    return read_map_from_bytes(yaml_bytes, lookup, name=str(yaml_path))


# -- writing ---------------------------------------------------------------------------


def map_files(occupancy_map: OccupancyMap, name: str = "map") -> dict[str, bytes]:
    """The files of a map as ``{file name: bytes}``: ``<name>.yaml`` and ``<name>.png``.

    Deterministic: the same map gives the same bytes (no timestamps in the PNG).
    """
    import yaml
    from PIL import Image

    m = occupancy_map
    image_name = f"{name}.png"
    doc = {
        "image": image_name,
        "mode": m.mode,
        "resolution": m.resolution,
        "origin": [float(v) for v in m.origin],
        "negate": int(m.negate),
        "occupied_thresh": m.occupied_thresh,
        "free_thresh": m.free_thresh,
    }
    buf = io.BytesIO()
    # (H, W) -> L, (H, W, 2|3|4) -> LA / RGB / RGBA: the file keeps the pixels as they are.
    Image.fromarray(np.ascontiguousarray(m.image)).save(buf, format="PNG", compress_level=6)
    return {
        f"{name}.yaml": yaml.safe_dump(doc, sort_keys=False).encode("utf-8"),
        image_name: buf.getvalue(),
    }


def write_map(occupancy_map: OccupancyMap, directory: str | Path, name: str = "map") -> Path:
    """Write ``<directory>/<name>.yaml`` and ``<name>.png`` so :func:`read_map` gives it back.

    Parameters
    ----------
    occupancy_map : OccupancyMap
    directory : str or Path
        Created if missing.
    name : str
        Base name of both files.

    Returns
    -------
    Path
        The yaml written; ``read_map(path).equals(occupancy_map)`` holds.
    """
    if not name or "/" in name or "\\" in name or name in (".", ".."):
        raise ConfigError(f"write_map needs a plain file name; got {name!r}.")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    files = map_files(occupancy_map, name)
    # each file atomically, the image before the yaml that names it: a kill in between
    # leaves no yaml pointing at a missing image
    for fname in sorted(files, key=lambda f: f.endswith(".yaml")):
        write_bytes_atomic(directory / fname, files[fname])
    return directory / f"{name}.yaml"
