"""The server's start-up and shutdown: port checks and their messages, ``--port`` validation,
SIGTERM (``docker stop``)."""
import operator
import pathlib
import signal
import socket
import threading
import time
import urllib.error
import urllib.request

import pytest

from app.ui import server
from app.ui.server import App, check_bind, main
from serving import open_tabs, start_app, wait_for

UNASSIGNED = "203.0.113.77"  # TEST-NET-3 (RFC 5737): an address no machine of ours has


def time_wait_port() -> int:
    """A port whose last connection is in TIME_WAIT on the listening side: the listener's
    side closes first, as a server stopped with open connections does. The listener sets
    SO_REUSEADDR as asyncio's servers (so viser's) do; Linux lets a new socket bind over the
    TIME_WAIT entry only if both have it."""
    with socket.socket() as listener:
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        listener.bind(("127.0.0.1", 0))
        listener.listen()
        port = listener.getsockname()[1]
        client = socket.create_connection(("127.0.0.1", port))
        conn, _ = listener.accept()
        conn.close()  # the server side closes first: its end goes to TIME_WAIT
        time.sleep(0.1)
        client.close()
    return port


def test_a_port_in_time_wait_counts_as_free():
    port = time_wait_port()
    with socket.socket() as plain, pytest.raises(OSError):  # what the old check did: refused
        plain.bind(("127.0.0.1", port))
    check_bind("127.0.0.1", port)
    app = App(port=port)
    try:
        assert app.port == port
    finally:
        app.stop()


def test_bind_errors_are_told_apart():
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        with pytest.raises(OSError, match="already in use"):
            check_bind("127.0.0.1", busy.getsockname()[1])
    with pytest.raises(OSError, match="unknown host") as exc:
        check_bind("no-such-host.invalid", 0)
    assert "in use" not in str(exc.value)
    with pytest.raises(OSError, match="not an address of this machine") as exc:
        check_bind(UNASSIGNED, 0)
    assert "in use" not in str(exc.value)


def test_cli_reports_a_bad_host_without_a_traceback(capsys):
    assert main(["--host", UNASSIGNED, "--port", "0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: cannot bind 203.0.113.77: not an address of this machine")
    assert "Traceback" not in err


@pytest.mark.parametrize("text", ["99999", "-1", "http"])
def test_port_is_validated_by_argparse(text, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--port", text])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "argument --port: expected a port number 0 to 65535, got" in err and "Traceback" not in err


def test_sigterm_stops_the_app_gracefully():
    served = start_app()
    t0 = time.monotonic()
    code = served.stop(signal.SIGTERM, timeout=15)
    assert code == 0, served.stderr
    assert time.monotonic() - t0 < 10
    assert "Traceback" not in served.stderr, served.stderr


def animate_threads() -> int:
    return sum(1 for t in threading.enumerate() if t.name == "animate" and t.is_alive())


class Counted(server.Session):
    """A Session that counts how many were built and closed."""
    built = closed = 0
    lock = threading.Lock()

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        with Counted.lock:
            Counted.built += 1

    def close(self):
        super().close()
        with Counted.lock:
            Counted.closed += 1


def counting(method, counts: dict[str, int], key: str):
    """``method`` wrapped to count its finished calls in ``counts[key]``."""
    def wrapper(self, client):
        try:
            return method(self, client)
        finally:
            counts[key] += 1  # one thread at a time per key is not guaranteed: the GIL makes += safe enough here

    return wrapper


@pytest.mark.slow
def test_tabs_that_close_at_once_leave_no_session_behind(monkeypatch):
    """Connect and disconnect callbacks run on viser's thread pool in any order, and a Session
    takes a while to build: a tab that closed during the build used to keep its Session and
    its 30 fps animation thread alive for good (on the code before the fix the first round
    times out)."""
    monkeypatch.setattr(server, "Session", Counted)
    Counted.built = Counted.closed = 0
    done = {"connect": 0, "disconnect": 0}
    monkeypatch.setattr(App, "_connect", counting(App._connect, done, "connect"))
    monkeypatch.setattr(App, "_disconnect", counting(App._disconnect, done, "disconnect"))
    app = App(port=0)
    try:
        baseline = animate_threads()
        url = f"ws://127.0.0.1:{app.port}"

        def settle(tabs: int) -> None:
            try:
                wait_for(lambda: done["connect"] == done["disconnect"] == tabs and Counted.built == Counted.closed
                         and not app.sessions and animate_threads() == baseline, timeout=60)
            except AssertionError:
                raise AssertionError(f"after {tabs} tabs: callbacks done {done}, sessions built {Counted.built}, "
                                     f"closed {Counted.closed}, open {len(app.sessions)}, "
                                     f"animation threads {animate_threads()} (baseline {baseline})") from None

        for round_ in range(1, 5):
            open_tabs(url, count=10)
            settle(10 * round_)
        open_tabs(url, count=3, hold=3.0)  # tabs that stay open get their sessions, then close
        settle(43)
        assert Counted.built >= 3  # sessions were really built (the test exercised the race)
    finally:
        app.stop()


@pytest.mark.slow
def test_a_closed_tab_prints_no_closed_connection_warning():
    """viser warns "Queued a … on a closed connection" when a handle of a tab that just closed
    is updated (the animation thread or a run finishing in that moment): normal use, not a
    fault, so the server silences exactly that warning."""
    served = start_app()
    try:
        # tabs closing at every stage of their session's life: during the build, while the
        # first run goes, while the animation plays (without the filter: 3 to 7 warnings)
        open_tabs(f"ws://127.0.0.1:{served.port}", holds=[0, 0, 0, 0.1, 0.2, 0.3, 0.5, 0.8, 1.2, 2.0])
        time.sleep(2.0)
    finally:
        code = served.stop()
    assert code == 0, served.stderr
    assert "closed connection" not in served.stderr, served.stderr


def listening_addresses() -> set[tuple[str, int]]:
    """(address, port) of every listening TCP socket of this process and its children."""
    import psutil

    me = psutil.Process()
    found = set()
    for proc in [me, *me.children(recursive=True)]:
        try:
            conns = proc.net_connections(kind="tcp")
        except psutil.NoSuchProcess:
            continue
        found |= {(c.laddr.ip, c.laddr.port) for c in conns if c.status == psutil.CONN_LISTEN}
    return found


def test_the_local_dask_cluster_is_loopback_only_has_no_dashboard_and_its_own_scratch_dir():
    app = App(port=0)
    scratch = pathlib.Path(app.scratch)
    try:
        client = app.study_client()
        assert client.submit(operator.add, 1, 2).result(timeout=60) == 3
        listening = listening_addresses()
        assert listening and all(ip in ("127.0.0.1", "::1") for ip, _ in listening), listening
        assert 8787 not in {port for _, port in listening}  # dask's default dashboard port
        http = client.scheduler_info()["services"]["dashboard"]  # distributed's name for its HTTP server
        for path in ("/status", "/info/main/workers.html", "/json/identity.json", "/health"):
            with pytest.raises(urllib.error.HTTPError) as exc:
                urllib.request.urlopen(f"http://127.0.0.1:{http}{path}", timeout=5)
            assert exc.value.code == 404, path
        dirs = client.run(lambda dask_worker: dask_worker.local_directory)
        assert len(dirs) == app.scheduler.workers
        assert all(pathlib.Path(d).is_relative_to(scratch) for d in dirs.values()), dirs
        assert scratch.name.startswith("tsmc-lab-") and scratch.is_dir()
    finally:
        app.stop()
    assert not scratch.exists()
