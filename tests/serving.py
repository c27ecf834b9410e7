"""Test helpers shared by the tests that run the app as a user would: in a subprocess, in a
fresh virtual environment (test_docker, test_readme_commands), or with a browserless
websocket client (test_server, test_guard). Not a test module itself."""
from __future__ import annotations

import asyncio
import os
import pathlib
import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.parse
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



class RawTab:
    """A browserless tab on a running server that sends raw viser messages, as a hostile page
    could (values no page's control sends: letters in a slider, NaN, an unknown option), and
    reads everything the server sends. Its own event loop runs in a thread; ``send`` waits until
    the message is written."""

    def __init__(self, url: str):
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, name="raw-tab", daemon=True)
        self.thread.start()
        self.ws = self._run(self._open(url))

    def _run(self, coroutine):
        return asyncio.run_coroutine_threadsafe(coroutine, self.loop).result(DEADLINE)

    async def _open(self, url: str):
        from websockets.asyncio.client import connect

        ws = await connect(url, subprotocols=[subprotocol()], open_timeout=DEADLINE, max_size=None)
        await ws.send(camera_message())
        self.reader = asyncio.ensure_future(drain(ws))
        return ws

    def send(self, message) -> None:
        """Send a viser message (e.g. ``GuiUpdateMessage(uuid, {"value": "abc"})``)."""
        import msgspec.msgpack

        self._run(self.ws.send(msgspec.msgpack.encode(message.as_serializable_dict())))

    def close(self) -> None:
        async def close() -> None:
            self.reader.cancel()
            await self.ws.close()

        try:
            self._run(close())
        finally:
            self.loop.call_soon_threadsafe(self.loop.stop)
            self.thread.join(DEADLINE)


def decode_frame(frame: bytes) -> list[dict]:
    """The messages of one frame the viser server sends: [8 bytes: msgpack size][8 bytes: its
    zstd size][zstd msgpack {"messages": …}][binary buffers, left unread] (viser's wire format,
    infra/_infra.py ``_message_producer``)."""
    import msgspec.msgpack
    import zstandard

    size = int.from_bytes(frame[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(frame[16:16 + size], max_output_size=int.from_bytes(frame[:8], "little"))
    return list(msgspec.msgpack.decode(inner)["messages"])


class RawPage(RawTab):
    """A :class:`RawTab` that also reads what the server sends, as a page does: each GUI
    component by uuid (its type, props, value) as it is made and updated. ``by_label`` and
    ``markdown`` find components; ``set`` sends a value as the page would."""

    def __init__(self, url: str):
        self.components: dict[str, dict] = {}
        self.history: list[str] = []  # the status line's contents, in the order they came
        self.times: list[float] = []  # when each came (time.perf_counter())
        self.lock = threading.Lock()
        super().__init__(url)

    async def _open(self, url: str):
        from websockets.asyncio.client import connect

        ws = await connect(url, subprotocols=[subprotocol()], open_timeout=DEADLINE, max_size=None)
        await ws.send(camera_message())
        self.reader = asyncio.ensure_future(self._read(ws))
        return ws

    async def _read(self, ws) -> None:
        from websockets.exceptions import ConnectionClosed

        try:
            async for frame in ws:
                if isinstance(frame, bytes):
                    self._take(decode_frame(frame))
        except ConnectionClosed:
            pass

    def _take(self, messages: list[dict]) -> None:
        with self.lock:
            for m in messages:
                kind = m.get("type", "")
                if kind.startswith("Gui") and "uuid" in m and "props" in m:
                    props = dict(m["props"])
                    if "_markdown" in props:  # (a markdown component's text; an HTML one's is "content")
                        props["content"] = props["_markdown"]
                    self.components[m["uuid"]] = {"type": kind, "props": props, "value": m.get("value")}
                    self._said(props.get("content"))
                elif kind == "GuiUpdateMessage" and m.get("uuid") in self.components:
                    c = self.components[m["uuid"]]
                    for key, value in m["updates"].items():
                        if key == "value":
                            c["value"] = value
                        else:
                            c["props"]["content" if key == "_markdown" else key] = value
                            if key in ("content", "_markdown"):
                                self._said(value)
                elif kind == "GuiRemoveMessage":
                    self.components.pop(m.get("uuid"), None)

    def _said(self, content) -> None:
        if isinstance(content, str) and content.startswith("**Status:**"):
            self.history.append(content)
            self.times.append(time.perf_counter())

    def by_label(self, label: str) -> tuple[str, dict]:
        """(uuid, component) of the component labelled ``label`` (AssertionError if none)."""
        with self.lock:
            for uuid, c in self.components.items():
                if c["props"].get("label") == label:
                    return uuid, c
        raise AssertionError(f"no component labelled {label!r}")

    def markdown(self, starts: str) -> str:
        """The content of the markdown or HTML component whose content starts with ``starts`` ("")."""
        with self.lock:
            for c in self.components.values():
                content = c["props"].get("content")
                if isinstance(content, str) and content.startswith(starts):
                    return content
        return ""

    def contains(self, text: str) -> bool:
        """Whether some markdown or HTML component's content holds ``text``."""
        with self.lock:
            return any(isinstance(c["props"].get("content"), str) and text in c["props"]["content"] for c in self.components.values())

    def set(self, label: str, value) -> None:
        """What the page sends when the control labelled ``label`` takes ``value`` (a click: True)."""
        from viser._messages import GuiUpdateMessage

        uuid, _ = self.by_label(label)
        self.send(GuiUpdateMessage(uuid, {"value": value}))


def share(page: "RawPage") -> tuple[str, str]:
    """Click the tab's Share link button: (the preset code of the case the link carries, the
    link), once the link differs from the one on show before."""
    before = page.markdown("Open this case")
    page.set("Share link", True)
    wait_for(lambda: page.markdown("Open this case") not in ("", before), what="a new share link")
    link = re.search(r"\]\((.+)\)", page.markdown("Open this case")).group(1)
    ws = urllib.parse.parse_qs(urllib.parse.urlsplit(link).query)["websocket"][0]
    return urllib.parse.urlsplit(ws).path.rsplit("/", 1)[1], link


# ---- the proxy of deploy/nginx.conf ------------------------------------------------------------

NGINX_CONF = ROOT / "deploy" / "nginx.conf"


def nginx_config(listen: int, apps: list[int], scratch: pathlib.Path) -> str:
    """deploy/nginx.conf with the compose addresses swapped for this machine's: nginx on
    127.0.0.1:``listen``, the ``apps`` ports as the upstream; its temporary files in ``scratch``."""
    text = NGINX_CONF.read_text()
    assert "server app:8080;" in text and "listen 8080;" in text
    text = text.replace("server app:8080;", " ".join(f"server 127.0.0.1:{p};" for p in apps))
    text = text.replace("listen 8080;", f"listen 127.0.0.1:{listen};")
    temp = "".join(f"    {kind}_temp_path {scratch / kind};\n" for kind in ("client_body", "proxy", "fastcgi", "uwsgi", "scgi"))
    return text.replace("http {\n", "http {\n" + temp, 1)


class Proxy:
    """Debian's nginx in the foreground on ``config``."""

    def __init__(self, config: str, scratch: pathlib.Path):
        nginx = shutil.which("nginx") or ("/usr/sbin/nginx" if pathlib.Path("/usr/sbin/nginx").exists() else None)
        assert nginx, "nginx is not installed (Debian: apt-get install nginx; .ci/run installs it)"
        (scratch / "nginx.conf").write_text(config)
        check = subprocess.run([nginx, "-t", "-p", f"{scratch}/", "-c", str(scratch / "nginx.conf")], capture_output=True, text=True)
        assert check.returncode == 0, check.stderr  # the project's configuration is valid nginx
        self.served = Served([nginx, "-p", f"{scratch}/", "-c", str(scratch / "nginx.conf"), "-g", "daemon off;"])

    def stop(self) -> None:
        self.served.stop()


def established(pid: int, port: int) -> int:
    """The open connections to ``port`` of the process ``pid`` (its tabs, through the proxy)."""
    import psutil

    return sum(1 for c in psutil.Process(pid).net_connections(kind="tcp")
               if c.status == psutil.CONN_ESTABLISHED and c.laddr.port == port)
