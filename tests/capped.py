"""Run a test's risky call in a forked child with a memory cap and a time limit.

Hostile inputs (tests/test_hostile.py, the fuzzer in tests/test_fuzz.py, the dashboard's
upload of them in tests/test_app.py) are refused by limits that a regression could lose:
then the call inflates a zip bomb or expands a billion aliases in the test process itself,
and the suite hangs or takes the machine's memory (a YAML regression reached 4 GB after
200 s). :func:`capped` runs the call in a ``fork`` of the test process -- so it starts at
once, with everything already imported and the test's environment (monkeypatched
variables included) -- where ``RLIMIT_AS`` allows only ``memory`` bytes more than the
process already maps. The call's value or exception comes back through a pipe; a child
over the limit raises ``MemoryError`` in the test, one over ``seconds`` is killed and the
test gets :class:`TimeoutError`. So a regression fails in seconds instead of hanging.
"""

from __future__ import annotations

import os
import pickle
import resource
import select
import signal
import time
import traceback

#: room above what the test process already maps: Python, pandas and pyarrow need far less
#: to refuse a hostile file; inflating one needs gigabytes
MEMORY = 1536 * 2**20
#: a refusal takes well under a second (benchmarks/limits_bench.py); this is a hang guard
SECONDS = 30.0


def _mapped_bytes() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    raise OSError("no VmSize in /proc/self/status")  # pragma: no cover - Linux only


def _exception_parts(exc: BaseException) -> bytes:
    """The exception as (class, args, attributes, child traceback), pickled; the class is
    rebuilt without calling its ``__init__`` (BundleError's takes problems, not its
    message), so ``str`` and the attributes are the child's."""
    tb = "".join(traceback.format_exception(exc))
    try:
        return pickle.dumps(("raise", (type(exc), exc.args, dict(vars(exc)), tb)))
    except Exception:  # an attribute that does not pickle: the text still tells
        return pickle.dumps(("raise", (RuntimeError, (f"{type(exc).__name__}: {exc}",), {}, tb)))


def _child(write_fd: int, memory: int, fn, args, kwargs) -> None:
    try:
        cap = _mapped_bytes() + memory
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
        try:
            payload = pickle.dumps(("return", fn(*args, **kwargs)))
        except BaseException as exc:  # noqa: BLE001 - sent to the parent to raise there
            payload = _exception_parts(exc)
        with os.fdopen(write_fd, "wb") as out:
            out.write(payload)
    finally:
        os._exit(0)  # never back into pytest in the child


def capped(fn, *args, seconds: float = SECONDS, memory: int = MEMORY, **kwargs):
    """``fn(*args, **kwargs)`` in a forked child with ``memory`` bytes of address space above
    the parent's and ``seconds`` of wall time; its return value (which must pickle), or its
    exception raised here. ``MemoryError`` when the cap is hit, :class:`TimeoutError` when
    the time runs out (the child is killed), ``RuntimeError`` when the child dies."""
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - runs in the child
        os.close(read_fd)
        _child(write_fd, memory, fn, args, kwargs)
    os.close(write_fd)
    chunks, deadline = [], time.monotonic() + seconds
    try:
        while True:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([read_fd], [], [], left)[0]:
                os.kill(pid, signal.SIGKILL)
                raise TimeoutError(
                    f"{getattr(fn, '__name__', fn)} ran over {seconds:g} s "
                    "in its capped child, which was killed"
                )
            chunk = os.read(read_fd, 1 << 20)
            if not chunk:
                break
            chunks.append(chunk)
    finally:
        os.close(read_fd)
        _, status = os.waitpid(pid, 0)
    if not chunks:
        raise RuntimeError(
            f"the capped child of {getattr(fn, '__name__', fn)} died without "
            f"an answer (wait status {status})"
        )
    kind, value = pickle.loads(b"".join(chunks))
    if kind == "return":
        return value
    cls, exc_args, attrs, tb = value
    exc = cls.__new__(cls)
    exc.args = exc_args
    vars(exc).update(attrs)
    exc.add_note(f"(raised in the capped child)\n{tb}")
    raise exc
