"""The saved-model artifact: format name and version, canonical JSON, content hash, writes."""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
]


FORMAT_NAME = "causalnav-model"
FORMAT_VERSION = "1.0"


def _write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` atomically (one implementation for every file causalnav writes)."""
    from .._io import write_text_atomic

    return write_text_atomic(path, text)


def _canonical(content: Mapping) -> bytes:
    """The bytes the content hash covers: sorted keys, no whitespace, no NaN."""
    return json.dumps(
        content, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False
    ).encode("utf-8")


def _sha256(content: Mapping) -> str:
    return hashlib.sha256(_canonical(content)).hexdigest()
