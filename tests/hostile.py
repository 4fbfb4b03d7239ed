"""Hostile bundle files, built in memory at small cost (never committed as big files).

Used by tests/test_hostile.py, tests/test_app.py and the browser tests. The zip bomb is a
real one: a deflate stream that expands to gigabytes, made by repeating one fully flushed
compressed block (the deflate format allows it), so building it costs milliseconds and a
few megabytes while any reader that inflates it would allocate gigabytes.
"""

from __future__ import annotations

import functools
import io
import struct
import zipfile
import zlib

import yaml
from conftest import TINY_META, make_episodes

#: ``python -c CLI_CHILD VERB ...`` runs the CLI and prints ``maxrss KB`` last on stderr: the
#: peak resident memory (VmHWM) of this process image (ru_maxrss would include the parent's,
#: inherited through fork, on Linux). tests/test_hostile.py and benchmarks/limits_bench.py.
CLI_CHILD = (
    "import sys\n"
    "from causalnav.cli import main\n"
    "code = main(sys.argv[1:])\n"
    "hwm = [l.split()[1] for l in open('/proc/self/status') if l.startswith('VmHWM')]\n"
    "print('maxrss', hwm[0], file=sys.stderr)\n"
    "sys.exit(code)\n"
)

CSV_ROW = b"p1,p1-s1,0.0,0.0,0.0,0.0,4.0,0.0,-1.0,0.0,0.0,3,3\n"
CSV_HEADER = (
    b"participant_id,sample_id,t,robot_x,robot_y,robot_theta,goal_x,goal_y,"
    b"human_x,human_y,human_theta,competence,intention\n"
)


def _deflate_repeated(chunk: bytes, repeats: int, head: bytes = b"") -> tuple[bytes, int, int]:
    """Raw deflate of ``head + chunk * repeats``: (compressed, crc32, uncompressed size)."""
    c = zlib.compressobj(9, zlib.DEFLATED, -15)
    first = c.compress(head) + c.flush(zlib.Z_FULL_FLUSH)
    # after a full flush the compressor starts afresh, so one compressed chunk can repeat
    block = c.compress(chunk) + c.flush(zlib.Z_FULL_FLUSH)
    tail = c.flush(zlib.Z_FINISH)
    crc = zlib.crc32(head)
    for _ in range(repeats):
        crc = zlib.crc32(chunk, crc)
    return first + block * repeats + tail, crc, len(head) + len(chunk) * repeats


def _zip_raw(members: list[tuple[str, bytes, int, int, int]]) -> bytes:
    """A zip of pre-compressed members ``(name, data, crc, size, method)`` (no zip64)."""
    out = io.BytesIO()
    central = []
    for name, data, crc, size, method in members:
        offset = out.tell()
        fn = name.encode()
        out.write(
            struct.pack(
                "<4s5H3L2H", b"PK\x03\x04", 20, 0, method, 0, 0x21, crc, len(data), size, len(fn), 0
            )
        )
        out.write(fn)
        out.write(data)
        central.append(
            struct.pack(
                "<4s6H3L5H2L",
                b"PK\x01\x02",
                20,
                20,
                0,
                method,
                0,
                0x21,
                crc,
                len(data),
                size,
                len(fn),
                0,
                0,
                0,
                0,
                0,
                offset,
            )
            + fn
        )
    cd_start = out.tell()
    for c in central:
        out.write(c)
    cd_size = out.tell() - cd_start
    out.write(
        struct.pack(
            "<4s4H2LH", b"PK\x05\x06", 0, 0, len(central), len(central), cd_size, cd_start, 0
        )
    )
    return out.getvalue()


@functools.lru_cache(maxsize=4)
def zip_bomb(uncompressed: int = 3 * 2**30, table: str = "episodes.csv") -> bytes:
    """A bundle zip whose CSV table expands to ``uncompressed`` bytes (default 3 GiB) of
    valid-looking rows; a few MB on disk."""
    chunk = CSV_ROW * (2**20 // len(CSV_ROW))
    repeats = max(1, (uncompressed - len(CSV_HEADER)) // len(chunk))
    data, crc, size = _deflate_repeated(chunk, repeats, head=CSV_HEADER)
    meta = yaml.safe_dump(TINY_META).encode()
    return _zip_raw(
        [("dataset.yaml", meta, zlib.crc32(meta), len(meta), 0), (table, data, crc, size, 8)]
    )


@functools.lru_cache(maxsize=4)
def gzip_bomb_bytes(uncompressed: int = 3 * 2**30) -> bytes:
    """A gzip file (for ``episodes.csv.gz``) expanding to ``uncompressed`` bytes of CSV."""
    chunk = CSV_ROW * (2**20 // len(CSV_ROW))
    repeats = max(1, (uncompressed - len(CSV_HEADER)) // len(chunk))
    data, crc, size = _deflate_repeated(chunk, repeats, head=CSV_HEADER)
    header = b"\x1f\x8b\x08\x00\x00\x00\x00\x00\x02\xff"
    return header + data + struct.pack("<2L", crc, size & 0xFFFFFFFF)


def billion_laughs(levels: int = 30, width: int = 10) -> bytes:
    """A dataset.yaml whose ``provenance`` expands to ``width ** levels`` strings through
    aliases (the "billion laughs"); a few hundred bytes."""
    lines = ["name: laughs", "provenance:", '  l0: &l0 "lol"']
    for i in range(1, levels + 1):
        refs = ", ".join([f"*l{i - 1}"] * width)
        lines.append(f"  l{i}: &l{i} [{refs}]")
    return ("\n".join(lines) + "\n").encode()


def deep_yaml(depth: int = 100_000) -> bytes:
    """A dataset.yaml nested ``depth`` flow sequences deep."""
    return b"name: deep\nprovenance:\n  x: " + b"[" * depth + b"]" * depth + b"\n"


def zip_of(members: dict[str, bytes], top: str = "") -> bytes:
    """A zip of ``members``; already compressed ones (.gz, .png) are stored as they are."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in members.items():
            method = zipfile.ZIP_STORED if name.endswith((".gz", ".png")) else None
            zf.writestr(top + name, data, compress_type=method)
    return buf.getvalue()


def valid_members(
    n_participants: int = 2, samples_per_participant: int = 2, n_agents: int = 1
) -> dict[str, bytes]:
    """The files of a small valid bundle (dataset.yaml + episodes.csv)."""
    ep = make_episodes(n_participants, samples_per_participant, n_agents=n_agents)
    return {
        "dataset.yaml": yaml.safe_dump(TINY_META, sort_keys=False).encode(),
        "episodes.csv": ep.to_csv(index=False).encode(),
    }


def with_meta(doc_bytes: bytes) -> bytes:
    """A zip of the small valid bundle with ``dataset.yaml`` replaced."""
    m = valid_members()
    m["dataset.yaml"] = doc_bytes
    return zip_of(m)
