"""Recordings that arrive as bytes (the dashboard's uploads): staged on disk, then read.

rosbags reads files, so an uploaded recording is written into a private temporary folder
first: a ROS 1 ``.bag``, a bare ROS 2 ``.db3`` / ``.mcap`` file, or a ``.zip`` of a ROS 2
bag folder (``metadata.yaml`` and its storage files), whose members are checked as a zipped
bundle's are (paths inside the folder, sizes, compression ratio, member count:
``docs/bundle-format.md``, "Limits") before anything is extracted. The folder is removed when
the work is done, whatever happens; a refused upload raises
:class:`~causalnav.exceptions.BundleError` and leaves nothing behind.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

from ...exceptions import BundleError, Problem
from ..files import _open_zip
from ..format import Bundle
from .importer import import_bags
from .listing import BagListing, list_topics

__all__ = ["UPLOAD_SUFFIXES", "stage_upload", "list_upload", "import_upload"]

#: What the dashboard takes: a bag file, or a .zip of a ROS 2 bag folder.
UPLOAD_SUFFIXES = (".bag", ".db3", ".mcap", ".zip")


def _safe_name(name: str) -> str:
    base = Path(str(name).replace("\\", "/")).name
    return base if base not in ("", ".", "..") else "recording"


def stage_upload(data: bytes, name: str, folder: str | os.PathLike) -> Path:
    """Write one uploaded recording into ``folder``; returns the path rosbags should open.

    Parameters
    ----------
    data : bytes
    name : str
        The uploaded file's name: its suffix says what it is; a ``.zip`` becomes the bag
        folder ``<stem>/`` (its one top folder is dropped, as for a zipped bundle).
    folder : path
        An existing private folder (the caller's temporary directory).

    Raises
    ------
    BundleError
        An unknown suffix, a .zip that is not readable, holds no ``metadata.yaml`` or breaks
        a limit.
    """
    name = _safe_name(name)
    suffix = Path(name).suffix.lower()
    if suffix not in UPLOAD_SUFFIXES:
        raise BundleError(
            [
                Problem(
                    f"{name!r} is not a recording causalnav reads: expected a ROS 1 .bag, a ROS 2 "
                    f".db3 or .mcap file, or a .zip of a ROS 2 bag folder (metadata.yaml and its "
                    f"storage files); got {suffix or 'no extension'}."
                )
            ],
            source=name,
        )
    folder = Path(folder)
    if suffix != ".zip":
        path = folder / name
        path.write_bytes(data)
        return path
    files = _open_zip(data, name)
    members = sorted(files.members)
    if "metadata.yaml" not in members or any("/" in m for m in members):
        raise BundleError(
            [
                Problem(
                    f"{name!r} does not hold one ROS 2 bag folder: expected metadata.yaml and the "
                    f"storage files (.db3 or .mcap) side by side, got {members[:6]}"
                    + (" ..." if len(members) > 6 else "")
                    + ". Zip the bag folder itself, e.g. "
                    "'zip -r run1.zip run1'."
                )
            ],
            source=name,
        )
    bag = folder / Path(name).stem
    bag.mkdir()
    for member in members:
        try:
            content = files.read(member)
        except OSError as exc:  # a limit (the message names it) or a damaged member
            problem = getattr(exc, "problem", None) or Problem(str(exc), file=member)
            raise BundleError([problem], source=name) from None
        assert content is not None  # a member of the listing
        (bag / member).write_bytes(content)
    return bag


def list_upload(data: bytes, name: str) -> BagListing:
    """:func:`~causalnav.data.recordings.list_topics` of an uploaded recording."""
    with tempfile.TemporaryDirectory(prefix="causalnav-upload-") as tmp:
        return list_topics(stage_upload(data, name, tmp))


def import_upload(
    recordings: Sequence[tuple[bytes, str]],
    ratings: bytes,
    mapping: str,
    *,
    ratings_name: str = "ratings.csv",
) -> Bundle:
    """:func:`~causalnav.data.recordings.import_bags` of uploaded recordings.

    Parameters
    ----------
    recordings : sequence of (bytes, name)
        Each uploaded recording; the ratings sheet's ``bag`` column names them by file
        name (a zipped bag folder by the zip's name without ``.zip``).
    ratings : bytes
        The ratings sheet (CSV).
    mapping : str
        The mapping file's text (YAML).
    """
    with tempfile.TemporaryDirectory(prefix="causalnav-upload-") as tmp:
        root = Path(tmp)
        (root / "bags").mkdir()
        paths = [stage_upload(data, name, root / "bags") for data, name in recordings]
        sheet = root / _safe_name(ratings_name)
        sheet.write_bytes(ratings)
        (root / "mapping.yaml").write_text(mapping, encoding="utf-8")
        return import_bags(paths, sheet, root / "mapping.yaml")
