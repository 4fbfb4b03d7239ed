"""The server's own cost: N concurrent sessions over Streamlit's websocket protocol, no
browser (what a lab's server pays; the browsers run on the users' computers).

Run from the repository root::

    python benchmarks/server_bench.py --sessions 1 8 32 [--pages Explain Counterfactual]

Starts ``streamlit run app.py`` and ``streamlit run benchmarks/bare_page.py`` (a title, a
slider, a line of text: the baseline) on free loopback ports. Each session connects to
``/_stcore/stream`` (subprotocol ``streamlit``), sends a ``BackMsg`` whose ``rerun_script``
carries the page name and ``?sample=P01_S48`` (built with ``streamlit.proto``), and reads
``ForwardMsg``s until ``script_finished`` is ``FINISHED_SUCCESSFULLY``: that is one *load*.
It then asks for two more runs (``rerun_script`` again, the same query): two *reruns*. A run
that ends otherwise, a "Page not found", or an exception element on the page counts as an
error. One warm-up session per page runs first (caches filled, modules imported), then, for
each N, N sessions start at once.

Prints ONE JSON object: per page and N, ``load_p50_s`` / ``load_p95_s`` and
``rerun_p50_s`` / ``rerun_p95_s`` (over every session), ``errors``, ``cpu_ms_per_run``
(the server's CPU time, all threads, over the wave, per run: what one run costs it however
busy the machine is), the ratio of each to the bare page's at the same N, and
``rss_per_session_mib``: the server's resident memory with the N sessions connected minus
before they connected, over N. Every
wait is bounded (``--timeout`` per run); the servers are stopped by their pids at the end.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from _server import Server, machine  # benchmarks/_server.py, beside this file

ROOT = Path(__file__).resolve().parents[1]
BARE = Path(__file__).resolve().parent / "bare_page.py"
QUERY = "sample=P01_S48"
TARGETS = {"explain_ratio_p50": 2.0, "load_p95_s_at_32": 3.0}


# --- one session over the protocol ----------------------------------------------------------


@dataclass
class Run:
    """What one script run sent: its wall time, how it ended and what it showed."""

    seconds: float
    status: str  # FINISHED_SUCCESSFULLY, ..., or "timeout"
    page_not_found: bool = False
    exceptions: list = field(default_factory=list)
    texts: list = field(default_factory=list)  # markdown, captions, alerts, titles

    @property
    def ok(self) -> bool:
        return (
            self.status == "FINISHED_SUCCESSFULLY"
            and not self.page_not_found
            and not self.exceptions
        )


def rerun_message(page_name: str, query_string: str) -> bytes:
    from streamlit.proto.BackMsg_pb2 import BackMsg

    msg = BackMsg()
    msg.rerun_script.query_string = query_string
    msg.rerun_script.page_name = page_name
    return msg.SerializeToString()


def _texts(element) -> list[str]:
    kind = element.WhichOneof("type")
    if kind in ("markdown", "heading", "alert", "text"):
        return [getattr(element, kind).body]
    return []


async def read_run(ws, timeout: float) -> Run:
    """Read ForwardMsgs until the run ends (``script_finished``, not a fragment's)."""
    from streamlit.proto.ForwardMsg_pb2 import ForwardMsg

    t0 = time.perf_counter()
    run = Run(0.0, "timeout")
    deadline = t0 + timeout
    while True:
        left = deadline - time.perf_counter()
        if left <= 0:
            break
        try:
            data = await asyncio.wait_for(ws.recv(), timeout=left)
        except TimeoutError:
            break
        msg = ForwardMsg.FromString(data)
        kind = msg.WhichOneof("type")
        if kind == "page_not_found":
            run.page_not_found = True
        elif kind == "delta" and msg.delta.WhichOneof("type") == "new_element":
            el = msg.delta.new_element
            if el.WhichOneof("type") == "exception":
                run.exceptions.append(f"{el.exception.type}: {el.exception.message}")
            run.texts.extend(_texts(el))
        elif kind == "script_finished":
            status = ForwardMsg.ScriptFinishedStatus.Name(msg.script_finished)
            if status == "FINISHED_FRAGMENT_RUN_SUCCESSFULLY":
                continue
            run.status = status
            if status != "FINISHED_EARLY_FOR_RERUN":
                break
    run.seconds = time.perf_counter() - t0
    return run


class Session:
    """One browser-less session: ``async with Session(base) as s: await s.run(...)``."""

    def __init__(self, base: str, timeout: float = 120.0):
        self.url = f"ws://{base}/_stcore/stream"
        self.timeout = timeout
        self.ws = None

    async def __aenter__(self) -> Session:
        import websockets

        self.ws = await asyncio.wait_for(
            websockets.connect(
                self.url, subprotocols=["streamlit"], max_size=2**28, open_timeout=self.timeout
            ),
            timeout=self.timeout,
        )
        return self

    async def __aexit__(self, *exc) -> None:
        await self.ws.close()

    async def run(self, page_name: str, query_string: str = "") -> Run:
        t0 = time.perf_counter()
        await self.ws.send(rerun_message(page_name, query_string))
        run = await read_run(self.ws, self.timeout)
        run.seconds = time.perf_counter() - t0
        return run


# --- the benchmark --------------------------------------------------------------------------


async def _session(
    base: str,
    page: str,
    query: str,
    reruns: int,
    timeout: float,
    connected: asyncio.Event,
    hold: asyncio.Event,
    n_done: list,
) -> dict:
    t0 = time.perf_counter()
    async with Session(base, timeout) as s:
        load = await s.run(page, query)
        load.seconds = time.perf_counter() - t0  # connecting is part of a load
        again = [await s.run(page, query) for _ in range(reruns)]
        n_done.append(1)
        if len(n_done) == n_done[0] + 1:  # the last session: everyone is connected
            connected.set()
        await asyncio.wait_for(hold.wait(), timeout=timeout)
    runs = [load, *again]
    return {
        "load": load.seconds,
        "reruns": [r.seconds for r in again],
        "errors": [
            f"{r.status}{' page_not_found' if r.page_not_found else ''} {r.exceptions}"
            for r in runs
            if not r.ok
        ],
    }


async def _wave(server: Server, page: str, query: str, n: int, reruns: int, timeout: float) -> dict:
    connected, hold = asyncio.Event(), asyncio.Event()
    n_done = [n]
    rss0, cpu0 = server.rss_mib(), server.cpu_s()
    tasks = [
        asyncio.create_task(
            _session(server.base, page, query, reruns, timeout, connected, hold, n_done)
        )
        for _ in range(n)
    ]
    try:
        await asyncio.wait_for(connected.wait(), timeout=timeout * (reruns + 2))
        rss1 = server.rss_mib()
    finally:
        hold.set()
    results = await asyncio.gather(*tasks, return_exceptions=True)
    await asyncio.sleep(0.5)
    cpu = server.cpu_s() - cpu0
    loads, reruns_s, errors = [], [], []
    for r in results:
        if isinstance(r, BaseException):
            errors.append(repr(r))
            continue
        loads.append(r["load"])
        reruns_s.extend(r["reruns"])
        errors.extend(r["errors"])
    return {
        "sessions": n,
        "load_p50_s": _pct(loads, 50),
        "load_p95_s": _pct(loads, 95),
        "rerun_p50_s": _pct(reruns_s, 50),
        "rerun_p95_s": _pct(reruns_s, 95),
        "errors": len(errors),
        "error_examples": errors[:3],
        "cpu_ms_per_run": round(1000 * cpu / (n * (1 + reruns)), 1),
        "rss_per_session_mib": round((rss1 - rss0) / n, 1),
        "rss_before_mib": round(rss0),
        "rss_with_sessions_mib": round(rss1),
    }


def _pct(values: list[float], q: float) -> float | None:
    import numpy as np

    return round(float(np.percentile(values, q)), 3) if values else None


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sessions", type=int, nargs="+", default=[1, 8, 32])
    parser.add_argument(
        "--pages",
        nargs="+",
        default=["Explain", "Counterfactual"],
        help="URL paths of the dashboard pages to load (with ?sample=P01_S48)",
    )
    parser.add_argument("--reruns", type=int, default=2)
    parser.add_argument("--timeout", type=float, default=120.0, help="seconds per run")
    args = parser.parse_args(argv)
    if any(n < 1 or n > 64 for n in args.sessions):
        parser.error("--sessions: each N must be between 1 and 64")
    load_before = os.getloadavg()[0]
    out: dict = {"query": QUERY, "reruns_per_session": args.reruns, "pages": {}}
    with tempfile.TemporaryDirectory(prefix="server-bench-") as tmp:
        servers = {
            "bare": Server(BARE, Path(tmp) / "bare.log"),
            "app": Server(ROOT / "app.py", Path(tmp) / "app.log"),
        }
        try:
            plan = [("bare", "bare", "", "")] + [(p, "app", p, QUERY) for p in args.pages]
            for label, key, page, query in plan:  # warm-up: one session per page
                warm = asyncio.run(_wave(servers[key], page, query, 1, args.reruns, args.timeout))
                out["pages"].setdefault(label, {})["warm_up"] = warm
            for n in args.sessions:
                for label, key, page, query in plan:
                    out["pages"][label][str(n)] = asyncio.run(
                        _wave(servers[key], page, query, n, args.reruns, args.timeout)
                    )
        finally:
            for s in servers.values():
                s.stop()
    for label in args.pages:
        for n in map(str, args.sessions):
            mine, bare = out["pages"][label][n], out["pages"]["bare"][n]
            mine["ratio_to_bare"] = {
                k: round(mine[k] / bare[k], 2) if mine[k] and bare[k] else None
                for k in (
                    "load_p50_s",
                    "load_p95_s",
                    "rerun_p50_s",
                    "rerun_p95_s",
                    "cpu_ms_per_run",
                )
            }
    out["machine"] = machine(load_before, "websockets")
    print(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
