"""A Streamlit server for the benchmarks that need one (server_bench.py, browser_bench.py):
``streamlit run SCRIPT`` on a free loopback port, waited for until it answers its health
check, stopped by its pid."""

from __future__ import annotations

import os
import platform
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def machine(load_before: float, *packages: str, **extra) -> dict:
    """The machine of a dashboard benchmark's run: cores, CPU, memory, Python, Streamlit and
    ``packages``' versions, ``extra``, and the load average before and after."""
    from importlib.metadata import version

    cpu = next(
        (
            line.split(":", 1)[1].strip()
            for line in Path("/proc/cpuinfo").read_text().splitlines()
            if line.startswith("model name")
        ),
        platform.processor(),
    )
    mem_kib = next(
        int(line.split()[1])
        for line in Path("/proc/meminfo").read_text().splitlines()
        if line.startswith("MemTotal")
    )
    return {
        "nproc": os.cpu_count(),
        "cpu": cpu,
        "ram_gib": round(mem_kib / 2**20, 1),
        "python": platform.python_version(),
        **{name: version(name) for name in ("streamlit", *packages)},
        **extra,
        "load_avg_1min_before": round(load_before, 2),
        "load_avg_1min_after": round(os.getloadavg()[0], 2),
    }


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """``streamlit run script`` on a free port of 127.0.0.1, ready once this returns.

    Parameters
    ----------
    script : Path
    log : Path
        Where the server's output goes (named in every error).
    cwd : Path, default the repository root
    env : dict, optional
        Added to this process's environment.
    ready_s : float, default 90
        How long it may take to answer ``/_stcore/health``; then it is stopped and
        ``RuntimeError`` raised, as when it exits before.

    Attributes
    ----------
    base : str
        ``127.0.0.1:<port>`` (for ``ws://`` URLs).
    url : str
        ``http://127.0.0.1:<port>``.
    startup_s : float
        Seconds from the start until the health check answered.
    """

    def __init__(
        self,
        script: Path,
        log: Path,
        *,
        cwd: Path = ROOT,
        env: dict | None = None,
        ready_s: float = 90.0,
    ):
        self.port = free_port()
        self.base = f"127.0.0.1:{self.port}"
        self.url = f"http://{self.base}"
        self._log = log.open("wb")
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "streamlit",
                "run",
                str(script),
                "--server.headless",
                "true",
                "--server.address",
                "127.0.0.1",
                "--server.port",
                str(self.port),
                "--browser.gatherUsageStats",
                "false",
                "--server.fileWatcherType",
                "none",
            ],
            cwd=cwd,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            env={**os.environ, **(env or {})},
        )
        t0 = time.perf_counter()
        while True:
            if self.proc.poll() is not None:
                self._log.close()
                raise RuntimeError(f"streamlit exited with {self.proc.returncode}; see {log}")
            try:
                with urllib.request.urlopen(f"{self.url}/_stcore/health", timeout=2) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            if time.perf_counter() - t0 > ready_s:
                self.stop()
                raise RuntimeError(f"streamlit did not answer within {ready_s:g} s; see {log}")
            time.sleep(0.1)
        self.startup_s = time.perf_counter() - t0

    def rss_mib(self) -> float:
        """The server's resident memory (Linux ``/proc``), MiB."""
        for line in Path(f"/proc/{self.proc.pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
        return float("nan")

    def cpu_s(self) -> float:
        """The CPU time the server has used so far, all threads, user + system (Linux
        ``/proc``), seconds."""
        fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def stop(self) -> None:
        """Terminate the server (kill it after 15 s) and close its log."""
        self.proc.terminate()
        try:
            self.proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=15)
        self._log.close()
