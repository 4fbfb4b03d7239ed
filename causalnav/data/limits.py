"""Resource limits on what an input file can make causalnav allocate or loop over.

A bundle (or a model file) is read only after cheap checks of what it claims to hold: the
uncompressed size of every zip member and its compression ratio (from the zip directory,
before inflating anything), the YAML size, nesting depth and alias expansion (from the event
stream, before building anything), the rows, columns and cells of the table (from the Parquet
footer or by counting CSV lines, before parsing), the pixels of every map image (from its
header, before decoding) and the samples, participants and pedestrians. A file beyond a
limit is refused with a :class:`~causalnav.exceptions.BundleError` (the CLI exits 2) that
names the limit and the environment variable raising it; the table of every limit is in
``docs/bundle-format.md`` ("Limits").

Each limit is read from its environment variable at every check (so a test or a server can
change it without re-importing), falling back to the default below.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

from ..exceptions import BundleError, ConfigError, Problem

__all__ = [
    "Limit",
    "LIMITS",
    "limit",
    "limit_message",
    "limit_problem",
    "over",
    "load_yaml",
]


@dataclass(frozen=True)
class Limit:
    """One resource limit.

    Attributes
    ----------
    env : str
        The environment variable that overrides the default (a positive integer).
    default : int
    what : str
        What is counted, for messages and the docs table.
    unit : str
        The unit of the count ("bytes", "rows", ...).
    """

    env: str
    default: int
    what: str
    unit: str


_MiB = 2**20

#: Every limit, by key. ``docs/bundle-format.md`` ("Limits") lists the same table.
LIMITS: dict[str, Limit] = {
    lim.env.removeprefix("CAUSALNAV_MAX_").lower(): lim
    for lim in (
        Limit(
            "CAUSALNAV_MAX_FILE_BYTES",
            256 * _MiB,
            "the size of one file of a bundle (a zip member uncompressed, or a file in a "
            "folder; a .csv.gz table once decompressed)",
            "bytes",
        ),
        Limit(
            "CAUSALNAV_MAX_BUNDLE_BYTES",
            512 * _MiB,
            "the size of a .zip bundle, and of all the files read from one bundle together "
            "(uncompressed)",
            "bytes",
        ),
        Limit(
            "CAUSALNAV_MAX_ZIP_RATIO",
            100,
            "the ratio of uncompressed to compressed size of a zip member (or of a .csv.gz) "
            "larger than 1 MiB",
            "x",
        ),
        Limit(
            "CAUSALNAV_MAX_ZIP_MEMBERS", 10_000, "the number of members of a .zip bundle", "members"
        ),
        Limit(
            "CAUSALNAV_MAX_YAML_BYTES",
            1 * _MiB,
            "the size of a YAML file (dataset.yaml, map.yaml)",
            "bytes",
        ),
        Limit(
            "CAUSALNAV_MAX_YAML_NODES",
            100_000,
            "the number of YAML values once every alias is expanded",
            "nodes",
        ),
        Limit(
            "CAUSALNAV_MAX_NESTING",
            64,
            "the nesting depth of lists and mappings in a YAML file",
            "levels",
        ),
        # rows and cells admit a study 10x the default (30,000 samples, 1.23 M rows x 27
        # columns) with room to spare; docs/bundle-format.md, "Limits"
        Limit("CAUSALNAV_MAX_ROWS", 2_000_000, "the rows of the episodes table", "rows"),
        Limit("CAUSALNAV_MAX_COLUMNS", 1_000, "the columns of the episodes table", "columns"),
        Limit("CAUSALNAV_MAX_CELLS", 60_000_000, "rows x columns of the episodes table", "cells"),
        Limit(
            "CAUSALNAV_MAX_PARQUET_ROW_GROUPS",
            10_000,
            "the row groups of a Parquet table",
            "row groups",
        ),
        Limit(
            "CAUSALNAV_MAX_PARQUET_METADATA_BYTES",
            16 * _MiB,
            "the footer (metadata) of a Parquet table",
            "bytes",
        ),
        Limit("CAUSALNAV_MAX_SAMPLES", 100_000, "the distinct sample_id values", "samples"),
        Limit(
            "CAUSALNAV_MAX_PARTICIPANTS",
            10_000,
            "the distinct participant_id values "
            "(cross-validation trains one model per participant)",
            "participants",
        ),
        Limit(
            "CAUSALNAV_MAX_AGENTS", 100, "the pedestrian tracks (agent_<k> column groups)", "agents"
        ),
        Limit("CAUSALNAV_MAX_MAPS", 64, "the scene folders under maps/", "maps"),
        Limit(
            "CAUSALNAV_MAX_MAP_PIXELS",
            25_000_000,
            "the pixels of one map image (width x height)",
            "pixels",
        ),
        Limit(
            "CAUSALNAV_MAX_TOTAL_MAP_PIXELS",
            50_000_000,
            "the pixels of all map images of a bundle together",
            "pixels",
        ),
        Limit("CAUSALNAV_MAX_MODEL_BYTES", 64 * _MiB, "the size of a model JSON file", "bytes"),
        Limit(
            "CAUSALNAV_MAX_RECORDING_POSES",
            20_000_000,
            "the poses kept from one recording "
            "(a bag or a tracker table) while it is imported (about 48 bytes each)",
            "poses",
        ),
    )
}


def limit(key: str) -> int:
    """The current value of limit ``key`` (a key of :data:`LIMITS`, e.g. ``"rows"``).

    Raises
    ------
    ConfigError
        When the environment variable is set to something other than a positive integer.
    """
    spec = LIMITS[key]
    raw = os.environ.get(spec.env)
    if raw is None or raw.strip() == "":
        return spec.default
    try:
        value = int(raw.replace("_", ""))
    except ValueError:
        value = 0
    if value < 1:
        raise ConfigError(
            f"environment variable {spec.env}={raw!r} is not a positive "
            f"integer; set it to a number of {spec.unit} (default "
            f"{spec.default:,}) or unset it."
        )
    return value


def limit_message(key: str, got: int | str, subject: str = "") -> str:
    """The sentence refusing ``got`` (a count or a description) above limit ``key``."""
    spec = LIMITS[key]
    value = limit(key)
    shown = f"{got:,}" if isinstance(got, int) else got
    subject = subject or spec.what
    return (
        f"{subject} is {shown} {spec.unit}, above the limit of {value:,} {spec.unit}. "
        f"If the file is genuine, raise the limit with the environment "
        f"variable {spec.env} (e.g. {spec.env}={2 * value}); see docs/bundle-format.md, "
        f"'Limits'."
    )


def limit_problem(key: str, got: int | str, subject: str = "", **where: Any) -> Problem:
    """A :class:`Problem` for :func:`limit_message`, with ``file=`` etc. as given."""
    return Problem(limit_message(key, got, subject), **where)


def over(key: str, value: int) -> bool:
    """True when ``value`` exceeds limit ``key``."""
    return value > limit(key)


# --- YAML ----------------------------------------------------------------------------------


def load_yaml(text: str, file: str) -> Any:
    """``yaml.safe_load(text)`` after checking size, nesting and alias expansion.

    The event stream (libyaml's and PyYAML's parsers are iterative) is walked once first:
    nesting deeper than ``CAUSALNAV_MAX_NESTING``, or more than ``CAUSALNAV_MAX_YAML_NODES``
    values once every alias is counted as the copy it stands for (the "billion laughs"), is
    refused before any Python object is built. Time and memory are linear in the text's
    length. libyaml (``yaml.CSafeLoader``) does the work when PyYAML has it; text it rejects
    is parsed again by the pure-Python loader, whose error message is the one raised.

    Raises
    ------
    BundleError
        A limit is exceeded (the message names it).
    yaml.YAMLError
        The text is not valid YAML.
    """
    import yaml

    n_bytes = len(text.encode("utf-8")) if len(text) * 4 > limit("yaml_bytes") else len(text)
    if over("yaml_bytes", n_bytes):
        raise BundleError(
            [limit_problem("yaml_bytes", n_bytes, "the YAML file", file=file)], source=file
        )
    fast = getattr(yaml, "CSafeLoader", None)  # libyaml: the same result, ~10x faster
    if fast is not None:
        try:
            _check_events(yaml.parse(text, Loader=fast), file)
            return yaml.load(text, Loader=fast)
        except yaml.YAMLError:
            pass  # parse again in Python: its error (line, column, problem) is the one shown
    _check_events(yaml.parse(text, Loader=yaml.SafeLoader), file)
    return yaml.load(text, Loader=yaml.SafeLoader)


def _check_events(events, file: str) -> None:
    """Walk a YAML event stream; refuse nesting deeper than ``CAUSALNAV_MAX_NESTING`` or
    more than ``CAUSALNAV_MAX_YAML_NODES`` values with every alias counted as its copy."""
    import yaml

    max_nodes, max_depth = limit("yaml_nodes"), limit("nesting")
    counts = [0]  # values so far in each open collection (expanded)
    anchored: list = []  # the anchor of each open collection
    sizes: dict[str | None, int] = {}  # anchor -> values (an event's may be None)

    def refuse(key: str, got: int | str, subject: str):
        raise BundleError([limit_problem(key, got, subject, file=file)], source=file)

    for ev in events:
        if isinstance(ev, yaml.AliasEvent):
            counts[-1] += sizes.get(ev.anchor, 1)
        elif isinstance(ev, yaml.ScalarEvent):
            counts[-1] += 1
            if ev.anchor:
                sizes[ev.anchor] = 1
        elif isinstance(ev, yaml.CollectionStartEvent):
            counts.append(1)
            anchored.append(ev.anchor)
            if len(anchored) > max_depth:
                refuse("nesting", len(anchored), "the YAML nesting depth")
        elif isinstance(ev, yaml.CollectionEndEvent):
            n = counts.pop()
            anchor = anchored.pop()
            if anchor:
                sizes[anchor] = n
            counts[-1] += n
        if counts[-1] > max_nodes:
            refuse(
                "yaml_nodes",
                f"at least {counts[-1]:,}",
                "the number of YAML values (aliases expanded)",
            )
