"""Loopback plumbing for the remote tests: a free TCP port on 127.0.0.1, ``armctl serve`` in a subprocess (peer
mode, multicast scouting off: nothing leaves the machine), client scripts in other processes."""

from __future__ import annotations

import json
import os
import queue
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
CONFIG = str(ROOT / "hardware_configs" / "wx250s.toml")
START_TIMEOUT = 120.0  # s for a server to come up on a loaded machine (imports, the IK kernel's cache)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.pop("ZENOH_CONFIG", None)
    return env


@dataclass
class Served:
    """A running ``armctl serve``: its process, endpoint and the JSON line it printed."""

    process: subprocess.Popen[str]
    endpoint: str
    info: dict[str, Any]
    stderr: list[str]

    def kill(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
        self.process.wait(30)

    def stop(self) -> int:
        if self.process.poll() is None:
            self.process.terminate()
        try:
            return self.process.wait(30)
        except subprocess.TimeoutExpired:
            self.process.kill()
            return self.process.wait(30)

    def rss_kb(self) -> int:
        for line in Path(f"/proc/{self.process.pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
        raise RuntimeError("no VmRSS")


def serve(*extra: str, config: str = CONFIG) -> Served:
    """Start ``armctl serve`` on a free loopback port and wait for its ready line."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    process = subprocess.Popen(
        [sys.executable, "-m", "armctl.cli.serve_cmd", config, "--listen", endpoint, "--json", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
        cwd=ROOT,
    )
    stderr: list[str] = []

    def collect() -> None:
        for text in iter(process.stderr.readline, ""):  # type: ignore[union-attr]
            stderr.append(text)

    threading.Thread(target=collect, daemon=True).start()
    line = _readline(_lines(process), START_TIMEOUT)
    if not line:
        process.kill()
        raise RuntimeError(f"armctl serve did not start: {''.join(stderr)}")
    return Served(process, endpoint, json.loads(line), stderr)


def sim_bus(config: str = CONFIG) -> tuple[subprocess.Popen[str], str]:
    """``armctl sim-bus`` (emulated servos on a pseudo-terminal, the twin behind them) and its port."""
    process = subprocess.Popen(
        [sys.executable, "-m", "armctl.cli", "sim-bus", config],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        env=_env(),
        cwd=ROOT,
    )
    port = _readline(_lines(process), START_TIMEOUT).strip()
    if not port:
        process.kill()
        raise RuntimeError("armctl sim-bus did not start")
    return process, port


def _lines(process: subprocess.Popen[str]) -> queue.Queue[str]:
    """A queue that a reader thread fills with the process's stdout lines ("" at the end)."""
    lines: queue.Queue[str] = queue.Queue()

    def read() -> None:
        for line in iter(process.stdout.readline, ""):  # type: ignore[union-attr]
            lines.put(line)
        lines.put("")

    threading.Thread(target=read, daemon=True).start()
    return lines


def _readline(lines: queue.Queue[str], timeout: float) -> str:
    try:
        return lines.get(timeout=timeout)
    except queue.Empty:
        return ""


@dataclass
class Client:
    """A client script running in its own process, its stdout read line by line."""

    process: subprocess.Popen[str]
    lines: queue.Queue[str]

    def wait_for(self, expected: str, timeout: float = 60.0) -> str:
        """The first stdout line containing ``expected`` (AssertionError if the script ends or times out)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            line = _readline(self.lines, max(0.05, deadline - time.monotonic()))
            if expected in line:
                return line
            if line == "" and self.process.poll() is not None:
                break
        self.kill()
        raise AssertionError(f"the client never printed {expected!r}: {self.process.stderr.read()}")  # type: ignore[union-attr]

    def finish(self, timeout: float = 60.0) -> tuple[int, str]:
        """Its exit code and stderr."""
        try:
            self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            self.kill()
        return self.process.returncode, self.process.stderr.read()  # type: ignore[union-attr]

    def kill(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait(30)


def client_process(script: str, *args: str) -> Client:
    """Run a client ``script`` (Python source; ``sys.argv[1:]`` = ``args``) in its own process. Its armctl
    errors end it as the CLI would: one line on stderr, the error's exit code."""
    wrapped = (
        "import sys\n"
        "from armctl.errors import ArmctlError\n"
        "try:\n" + "".join(f"    {line}\n" for line in script.strip().splitlines()) + "except ArmctlError as exc:\n"
        "    print(f'{type(exc).__name__}: {exc}', file=sys.stderr, flush=True)\n"
        "    sys.exit(exc.exit_code)\n"
    )
    process = subprocess.Popen(
        [sys.executable, "-c", wrapped, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
        cwd=ROOT,
    )
    return Client(process, _lines(process))


def wait_until(predicate: Any, timeout: float, interval: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(interval)
    return bool(predicate())
