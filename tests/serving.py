"""Test helpers shared by the tests that run the app as a user would: in a subprocess, in a
fresh virtual environment (test_docker, test_readme_commands), or with a browserless
websocket client (test_server, test_guard). Not a test module itself."""
from __future__ import annotations

import asyncio
import os
import pathlib
import shlex
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Sequence

from deadlines import DEADLINE

from test_browser import wait_for  # noqa: F401  (one helper for every test module)

ROOT = pathlib.Path(__file__).resolve().parents[1]
READY = "tsmc-lab is running"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Served:
    """A server process whose stdout and stderr are read in the background (no pipe fills)."""

    def __init__(self, cmd: Sequence[str], cwd: pathlib.Path = ROOT, env: dict[str, str] | None = None):
        self.cmd = list(cmd)
        self.proc = subprocess.Popen(self.cmd, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self._out: list[str] = []
        self._err: list[str] = []
        self._readers = [threading.Thread(target=self._drain, args=(stream, lines), daemon=True)
                         for stream, lines in ((self.proc.stdout, self._out), (self.proc.stderr, self._err))]
        for t in self._readers:
            t.start()

    @staticmethod
    def _drain(stream, lines: list[str]) -> None:
        for line in stream:
            lines.append(line)

    @property
    def stdout(self) -> str:
        return "".join(self._out)

    @property
    def stderr(self) -> str:
        return "".join(self._err)

    def wait_for(self, text: str, timeout: float = DEADLINE) -> None:
        """Wait until ``text`` is on stdout; fail with the output if the process ends first."""
        end = time.monotonic() + timeout
        while text not in self.stdout:
            if self.proc.poll() is not None:
                self.join()
                raise AssertionError(f"{shlex.join(self.cmd)} exited with {self.proc.returncode} before printing {text!r}:\n{self.stdout}\n{self.stderr}")
            if time.monotonic() > end:
                raise AssertionError(f"no {text!r} within {timeout} s:\n{self.stdout}\n{self.stderr}")
            time.sleep(0.05)

    def join(self, timeout: float = 5.0) -> None:
        """Wait for the readers to reach the end of both streams (after the process ended)."""
        for t in self._readers:
            t.join(timeout)

    def stop(self, sig: int = signal.SIGTERM, timeout: float = DEADLINE) -> int:
        """Send ``sig`` (if still running), wait, and return the exit code (kills after ``timeout``)."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        self.join()
        return self.proc.returncode


def start_app(args: Sequence[str] = (), python: str = sys.executable, port: int | None = None,
              env: dict[str, str] | None = None, cwd: pathlib.Path = ROOT) -> Served:
    """``python -m app --port PORT ARGS`` in a subprocess, returned once it says it is running."""
    port = free_port() if port is None else port
    served = Served([python, "-m", "app", "--port", str(port), *args], cwd=cwd,
                    env=None if env is None else {**os.environ, **env})
    served.port = port  # type: ignore[attr-defined]
    served.wait_for(READY)
    return served


def wait_http(url: str, served: Served | None = None, timeout: float = DEADLINE) -> bytes:
    """GET ``url`` until it answers 200 (the body); fails early if ``served`` exits."""
    end = time.monotonic() + timeout
    while True:
        try:
            return urllib.request.urlopen(url, timeout=2).read()
        except urllib.error.HTTPError:
            raise
        except OSError:
            if served is not None and served.proc.poll() is not None:
                served.join()
                raise AssertionError(f"server exited with {served.proc.returncode}:\n{served.stdout}\n{served.stderr}")
            if time.monotonic() > end:
                raise
            time.sleep(0.3)


def fresh_venv(where: pathlib.Path) -> str:
    """A new virtual environment under ``where``; returns its python."""
    venv = where / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    return str(venv / "bin" / "python")


def run_pip(python: str, command: str, cwd: pathlib.Path = ROOT) -> None:
    """Run a ``pip ...`` command line (as written in a Dockerfile or the README) with ``python -m``."""
    words = shlex.split(command)
    assert words[0] == "pip", command
    done = subprocess.run([python, "-m", *words], cwd=cwd, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, f"{command} failed:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"


# ---- a browserless viser client ----------------------------------------------------------------

def camera_message() -> bytes:
    """The first message a viser page sends; viser counts a client as connected (and runs
    on_client_connect) only once it arrives."""
    import msgspec.msgpack
    from viser._messages import ViewerCameraMessage

    msg = ViewerCameraMessage(wxyz=(1.0, 0.0, 0.0, 0.0), position=(0.0, 0.0, 3.0), fov=1.0, near=0.01, far=100.0,
                              image_height=480, image_width=640, look_at=(0.0, 0.0, 0.0), up_direction=(0.0, 0.0, 1.0))
    return msgspec.msgpack.encode(msg.as_serializable_dict())


def subprotocol() -> str:
    import viser

    return f"viser-v{viser.__version__}"


async def drain(ws) -> None:
    """Read everything a websocket client ``ws`` receives until it closes."""
    from websockets.exceptions import ConnectionClosed

    try:
        async for _ in ws:
            pass
    except ConnectionClosed:
        pass


async def open_tab(url: str, hold: float = 0.0, headers: dict[str, str] | None = None) -> None:
    """Connect like a page (subprotocol, camera message), stay ``hold`` seconds reading what
    the server sends (a client that does not read stalls the server's writes and then its
    closing handshake), close."""
    from websockets.asyncio.client import connect

    async with connect(url, subprotocols=[subprotocol()], additional_headers=headers, open_timeout=10) as ws:
        await ws.send(camera_message())

        reader = asyncio.create_task(drain(ws))
        await asyncio.sleep(hold)
        reader.cancel()


async def slow_tab(url: str, hold: float, reads: bool, built: Callable[[], None] = lambda: None) -> None:
    """Connect like a page, read its first 50 messages (its session is built by then: the panel
    comes in the first ten), say so (``built()``), then stay ``hold`` seconds reading everything
    (``reads``) or nothing more: a stalled or hostile client, which answers no closing handshake."""
    from websockets.asyncio.client import connect

    async with connect(url, subprotocols=[subprotocol()], open_timeout=DEADLINE, max_size=None) as ws:
        await ws.send(camera_message())
        for _ in range(50):
            await ws.recv()
        built()

        reader = asyncio.create_task(drain(ws)) if reads else None
        await asyncio.sleep(hold)
        if reader is not None:
            reader.cancel()


def open_tabs(url: str, count: int = 0, hold: float = 0.0, holds: Sequence[float] = ()) -> None:
    """``count`` tabs that connect at once and close after ``hold`` seconds, and one more per
    entry of ``holds``, each closing after its own time."""
    async def all_tabs() -> None:
        await asyncio.gather(*(open_tab(url, h) for h in [hold] * count + list(holds)))

    asyncio.run(all_tabs())


def handshake_status(url: str, headers: dict[str, str] | None = None) -> int:
    """The HTTP status of a websocket handshake to ``url`` (101 when accepted)."""
    from websockets.asyncio.client import connect
    from websockets.exceptions import InvalidStatus

    async def attempt() -> int:
        try:
            async with connect(url, subprotocols=[subprotocol()], additional_headers=headers, open_timeout=10):
                return 101
        except InvalidStatus as exc:
            return exc.response.status_code

    return asyncio.run(attempt())

