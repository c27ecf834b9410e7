"""The server's life: port checks and their messages, ``--port`` and token options, the
addresses printed at start, sessions of tabs that close at once, the closed-connection
warning, the dask cluster's ports and scratch directory, SIGTERM (``docker stop``)."""
import operator
import pathlib
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request

import pytest
from deadlines import DEADLINE
from serving import ROOT, open_tabs, start_app, wait_for

from app.ui.server import app as server, cli
from app.ui.web import links
from app.ui.server.cli import main
from app.ui.server.app import App, check_bind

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
    """Exit code 0 (a process killed after the deadline would have -9), no traceback. How fast it
    stops is a machine's speed: the deadline only bounds a hang (an idle machine takes ≈ 1 s)."""
    served = start_app()
    code = served.stop(signal.SIGTERM, timeout=DEADLINE)
    assert code == 0, served.stderr
    assert "Traceback" not in served.stderr, served.stderr
    assert "Timeout (" not in served.stderr and "Thread 0x" not in served.stderr  # no stack dump: it did not hang


def test_sigterm_with_six_tabs_ends_within_dockers_grace():
    """Issue 25: SIGTERM with six open tabs took 7 s (three of them stalled: websockets waits 10 s
    for a closing handshake they never answer), 30 s under load (sessions closed one by one while
    the websocket kept serving); docker stop kills after 10 s. The process itself says when its
    stop passes docker's grace (cli.DOCKER_GRACE): it must not. tests/test_under_load.py runs this
    with two busy processes per core."""
    import asyncio

    from serving import slow_tab

    served = start_app()
    url = f"ws://127.0.0.1:{served.port}"
    built: list[int] = []
    all_built = threading.Event()

    def one_more() -> None:
        built.append(1)
        if len(built) == 6:
            all_built.set()

    async def tabs() -> None:
        await asyncio.gather(*(slow_tab(url, DEADLINE, reads=i < 3, built=one_more) for i in range(6)), return_exceptions=True)

    threading.Thread(target=lambda: asyncio.run(tabs()), daemon=True).start()
    assert all_built.wait(DEADLINE), served.stderr
    code = served.stop(signal.SIGTERM, timeout=DEADLINE)
    assert code == 0, served.stderr
    assert "docker stop's grace" not in served.stderr, served.stderr
    assert "Traceback" not in served.stderr, served.stderr


def test_a_stop_closes_the_tabs_at_once_and_accepts_no_new_one(monkeypatch):
    """Issue 25: App.stop closed the sessions one by one (a close joins the tab's threads: seconds
    each under load) while the server went on accepting. Now every new request gets 503 and the six
    sessions close at once: each close below waits until all six are closing (on the old code the
    first waits alone until the deadline)."""
    from serving import handshake_status

    app = App(port=0)
    url = f"ws://127.0.0.1:{app.port}"
    threading.Thread(target=open_tabs, args=(url, 6, DEADLINE), daemon=True).start()
    wait_for(lambda: len(app.sessions) == 6 and all(s.runs.result is not None for s in app.sessions.values()))
    together = threading.Barrier(6, timeout=DEADLINE)
    answered: list[int] = []
    for s in app.sessions.values():
        close = s.close

        def slow_close(close=close) -> None:
            if together.wait() == 0:  # one of them, while all six are closing: a new tab is refused
                answered.append(handshake_status(url))
            close()

        s.close = slow_close
    app.stop()
    assert answered == [503] and not together.broken


def _stop_with(stop, monkeypatch, note=0.1) -> list[str]:
    """Run serve_until_stopped on a fake app whose stop is ``stop``, stopped by a SIGTERM from a
    helper thread; the lines it says."""
    monkeypatch.setattr(cli, "STOP_NOTE", note)
    lines: list[str] = []

    class Fake:
        def stop(self):
            stop(lines)

    threading.Thread(target=lambda: (time.sleep(0.2), signal.pthread_kill(threading.main_thread().ident, signal.SIGTERM)),
                     daemon=True).start()
    cli.serve_until_stopped(Fake(), say=lines.append)
    return lines


def test_a_slow_stop_says_in_one_line_what_it_waits_for(monkeypatch):
    """Stopping a busy server: one line naming the threads still alive, no stack dump (the old
    stop printed ~60 lines of every thread's stack after 8 s, which read as a crash)."""
    def slow(lines):
        end = time.monotonic() + DEADLINE
        while not lines and time.monotonic() < end:  # waits for the line, as a busy stop would
            time.sleep(0.02)

    lines = _stop_with(slow, monkeypatch)
    assert len(lines) == 1 and lines[0].startswith("still stopping after 0.1 s:") and "threads alive" in lines[0]
    assert "stack dump follows" in lines[0]


def test_a_quick_stop_says_nothing(monkeypatch):
    lines = _stop_with(lambda lines: None, monkeypatch, note=2.0)
    time.sleep(2.5)  # past the note's time: a timer not cancelled would have spoken
    assert lines == []


def test_a_sigterm_that_another_thread_takes_still_stops_the_app():
    """The kernel gives a process-directed signal to any thread that does not block it (here one
    of viser's, dask's or OpenMP's); Python runs the handler in the main thread only once that
    wakes. The main thread slept for an hour at a time, so such a SIGTERM went unseen until the
    test's 15 s kill (seen twice: CI, and a local full run). Here the signal goes to a helper
    thread on purpose."""
    stopped = []

    class Fake:
        def stop(self):
            stopped.append(time.monotonic())

    def send():
        time.sleep(0.3)
        sent.append(time.monotonic())
        signal.pthread_kill(threading.get_ident(), signal.SIGTERM)  # this thread, not the main one
        time.sleep(5.0)
        if not stopped:  # the broken behaviour: wake the main thread so the test can fail, not hang
            signal.pthread_kill(threading.main_thread().ident, signal.SIGTERM)

    sent: list[float] = []
    helper = threading.Thread(target=send, daemon=True)
    helper.start()
    cli.serve_until_stopped(Fake())
    assert stopped and stopped[0] - sent[0] < 1.0, "the SIGTERM waited for the main thread to wake"
    assert signal.getsignal(signal.SIGTERM) is not cli._on_sigterm  # the previous handler is back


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
                         and not app.sessions and animate_threads() == baseline, timeout=DEADLINE)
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


# ---- the addresses printed at start ------------------------------------------------------------

class FakeUDP:
    """A UDP socket whose connect() picks ``address`` (or fails: no route)."""

    def __init__(self, address: str | None):
        self.address = address

    def __call__(self, family, kind):  # stands in for socket.socket
        assert kind == socket.SOCK_DGRAM
        return self

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def connect(self, target):
        if self.address is None:
            raise OSError(101, "Network is unreachable")

    def getsockname(self):
        return (self.address, 40000)


def fake_network(monkeypatch, route: str | None, by_name: list[str] | Exception):
    def getaddrinfo(host, port, family=0, kind=0, *args):
        if isinstance(by_name, Exception):
            raise by_name
        return [(socket.AF_INET6 if ":" in ip else socket.AF_INET, kind, 6, "", (ip, 0)) for ip in by_name]

    monkeypatch.setattr(links.socket, "socket", FakeUDP(route))
    monkeypatch.setattr(links.socket, "getaddrinfo", getaddrinfo)
    monkeypatch.setattr(links.socket, "gethostname", lambda: "lab-pc")


def test_lan_addresses_from_the_route_and_the_host_name(monkeypatch):
    fake_network(monkeypatch, "192.168.1.20", ["127.0.1.1", "10.0.0.5", "192.168.1.20", "169.254.3.4"])
    assert links.lan_addresses() == ["192.168.1.20", "10.0.0.5"]  # no loopback, link-local or repeats


def test_lan_addresses_without_a_network(monkeypatch):
    fake_network(monkeypatch, None, socket.gaierror(-2, "Name or service not known"))
    assert links.lan_addresses() == []
    fake_network(monkeypatch, None, ["127.0.1.1"])  # Debian maps the host name to 127.0.1.1
    assert links.lan_addresses() == []


def test_the_addresses_to_open(monkeypatch):
    monkeypatch.setattr(links, "lan_addresses", lambda family=socket.AF_INET: ["10.0.0.5"] if family == socket.AF_INET else ["fd00::5"])
    assert links.local_addresses("0.0.0.0", 9000) == ["http://10.0.0.5:9000/", "http://127.0.0.1:9000/"]
    assert links.local_addresses("::", 9000, "tok-tok-tok") == ["http://[fd00::5]:9000/?token=tok-tok-tok",
                                                                 "http://[::1]:9000/?token=tok-tok-tok"]
    assert links.local_addresses("127.0.0.1", 9000) == ["http://127.0.0.1:9000/"]
    assert links.local_addresses("::1", 9000) == ["http://[::1]:9000/"]


def test_python_m_app_on_every_interface_prints_addresses_students_can_type():
    served = start_app(["--host", "0.0.0.0"])
    try:
        served.wait_for("made for this run")  # the banner's last line (its lines may arrive one by one)
        out = served.stdout
        urls = [line.strip() for line in out.splitlines() if line.startswith("    http")]
        token = urls[-1].partition("?token=")[2]
        assert links.TOKEN.fullmatch(token), out  # generated: others can reach this server
        expected = [f"http://{ip}:{served.port}/?token={token}" for ip in links.lan_addresses()]
        assert urls == expected + [f"http://127.0.0.1:{served.port}/?token={token}"], out
        assert "0.0.0.0" not in out and "localhost" not in out and "╭" not in out  # not viser's banner
        assert "made for this run" in out
        assert urllib.request.urlopen(urls[-1], timeout=10).status == 200
        with pytest.raises(urllib.error.HTTPError) as exc:
            urllib.request.urlopen(f"http://127.0.0.1:{served.port}/", timeout=10)
        assert exc.value.code == 403
    finally:
        assert served.stop() == 0, served.stderr


def test_cli_token_choices(monkeypatch, capsys):
    args = cli.parser().parse_args
    assert cli.choose_token(args([]), {}) == (None, False)  # loopback: nobody else can reach it
    assert cli.choose_token(args([]), {"TSMC_LAB_TOKEN": "from-the-env"}) == ("from-the-env", False)
    assert cli.choose_token(args(["--token", "from-the-cli"]), {"TSMC_LAB_TOKEN": "from-the-env"}) == ("from-the-cli", False)
    token, generated = cli.choose_token(args(["--host", "0.0.0.0"]), {})
    assert generated and links.TOKEN.fullmatch(token)
    assert cli.choose_token(args(["--public-url", "https://lab.example.org"]), {})[1]
    assert cli.choose_token(args(["--host", "0.0.0.0", "--no-token"]), {"TSMC_LAB_TOKEN": "from-the-env"}) == (None, False)
    assert main(["--port", "0", "--token", "short"]) == 2
    assert "--token: the token must be 8 to 256 characters" in capsys.readouterr().err
    monkeypatch.setenv("TSMC_LAB_TOKEN", "bad token")
    assert main(["--port", "0"]) == 2
    assert "TSMC_LAB_TOKEN: the token must be" in capsys.readouterr().err
    monkeypatch.delenv("TSMC_LAB_TOKEN")
    assert main(["--port", "0", "--public-url", "https://lab.example.org/tsmc"]) == 2
    assert "--public-url: only scheme://host[:port]" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--token", "a-good-token", "--no-token"])
    assert "not allowed with argument" in capsys.readouterr().err


def test_an_open_server_without_a_token_says_so():
    served = start_app(["--host", "0.0.0.0", "--no-token"])
    try:
        assert "No access token: anyone who can reach port" in served.stdout
        assert "?token=" not in served.stdout
    finally:
        served.stop()


def test_the_command_line_answers_before_the_heavy_imports():
    """Issue "newcomer": `--help` and a bad option are answered before viser, Pinocchio and dask are
    imported (seconds idle, tens of seconds on a busy machine): parsing them imports none."""
    code = ("import sys\nfrom app.ui.server import cli\ntry:\n    cli.parser().parse_args(['--port', '99999'])\nexcept SystemExit:\n    pass\n"
            "print(sorted(m for m in ('viser', 'pinocchio', 'distributed', 'trimesh', 'app.core.sim') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout + out.stderr
    assert "expected a port number 0 to 65535, got 99999" in out.stderr


def test_a_taken_port_or_a_foreign_host_is_said_before_the_heavy_imports():
    """Issue 35: a taken port or an address of another machine was said only once the whole stack
    had been imported (5 s idle): the address is checked first, and nothing heavy is imported."""
    code = ("import socket, sys\nfrom app.ui.server import cli\nbusy = socket.socket(); busy.bind(('127.0.0.1', 0)); busy.listen()\n"
            "codes = [cli.main(['--port', str(busy.getsockname()[1])]), cli.main(['--host', sys.argv[1], '--port', '0'])]\n"
            "print(codes, sorted(m for m in ('viser', 'pinocchio', 'distributed', 'trimesh', 'app.core.sim') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code, UNASSIGNED], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert out.stdout.strip().splitlines()[-1] == "[2, 2] []", out.stdout + out.stderr
    first, second = out.stderr.strip().splitlines()
    assert first.startswith("error: port ") and "is already in use" in first
    assert second.startswith(f"error: cannot bind {UNASSIGNED}: not an address of this machine")


class Broken(Exception):
    """What a test makes a Session's build raise."""


@pytest.mark.parametrize("where", ["link", "first run"])
def test_a_session_whose_build_raises_closes_what_it_built(monkeypatch, where):
    """Issue 25 item 3: a Session whose build raised (a preset's OverflowError, once a viser
    "deque mutated during iteration") kept its 30 fps animation thread for good: it now closes
    what it built, before the first run (its link) or after it (the run in flight)."""
    app = App(port=0)
    try:
        warm = server.Session(app.server, scheduler=app.scheduler)  # the shared pool's threads, started once
        assert warm.wait_idle(DEADLINE)
        warm.close()
        before = {t.ident for t in threading.enumerate()}
        if where == "link":
            def decode(code):
                raise Broken("int too large to convert to float")

            monkeypatch.setattr("app.ui.tab.session.decode", decode)
        else:
            apply = server.Session.apply

            def apply_then_raise(self, *args, **kwargs):
                apply(self, *args, **kwargs)
                raise Broken("deque mutated during iteration")

            monkeypatch.setattr(server.Session, "apply", apply_then_raise)
        with pytest.raises(Broken):
            server.Session(app.server, scheduler=app.scheduler, preset_code="abc")
        wait_for(lambda: {t.ident for t in threading.enumerate()} <= before, DEADLINE, "the half-built tab's threads to end")
    finally:
        app.stop()


def test_a_tab_whose_session_raises_keeps_no_thread_and_the_server_serves_on(monkeypatch, capsys):
    """server._connect: the error goes to the log, the tab keeps nothing, the next tab opens."""
    done = {"connect": 0, "disconnect": 0}
    monkeypatch.setattr(App, "_connect", counting(App._connect, done, "connect"))
    apply = server.Session.apply
    broken = {"left": 1, "built": 0}

    def apply_once_broken(self, *args, **kwargs):
        apply(self, *args, **kwargs)
        if broken["left"]:
            broken["left"] -= 1
            raise Broken("deque mutated during iteration")
        broken["built"] += 1

    monkeypatch.setattr(server.Session, "apply", apply_once_broken)
    app = App(port=0)
    try:
        baseline = animate_threads()
        url = f"ws://127.0.0.1:{app.port}"
        open_tabs(url, count=1, hold=1.0)
        wait_for(lambda: done["connect"] == 1 and animate_threads() == baseline and not app.tabs.building,
                 DEADLINE, "the broken tab's connect to end, closing its animation")
        assert not app.sessions and "Broken: deque mutated during iteration" in capsys.readouterr().err
        done["connect"] = 0
        open_tabs(url, holds=[3.0])  # the next tab gets its Session
        wait_for(lambda: done["connect"] == 1 and broken["built"] == 1 and not app.sessions
                 and animate_threads() == baseline, DEADLINE, "the next tab's Session, built and closed")
    finally:
        app.stop()


def test_the_banner_gives_the_teachers_address_first_and_the_students_last():
    served = start_app(["--teacher-token", "teacher-secret-1"])
    try:
        served.wait_for(f"http://127.0.0.1:{served.port}/\n")
        lines = served.stdout.splitlines()
        teacher = next(line for line in lines if line.startswith("The teacher's address"))
        assert teacher.endswith(f"http://127.0.0.1:{served.port}/?teacher=teacher-secret-1")
        assert lines.index(teacher) < lines.index(next(line for line in lines if line.startswith("tsmc-lab is running")))
        assert lines[-1].strip() == f"http://127.0.0.1:{served.port}/"
    finally:
        assert served.stop() == 0, served.stderr


def test_a_tabs_address_is_the_trusted_proxys_word_and_nobody_elses():
    """Behind a reverse proxy every websocket comes from the proxy (issue 35: the whole class
    shared one long-job cap): from a --trusted-proxy the address is its X-Real-IP; from anyone
    else the header is not read (a student cannot name another address to escape the cap)."""
    from types import SimpleNamespace

    from app.ui.web.links import check_proxies, peer_of

    from websockets.datastructures import Headers

    def server(peer, headers):
        given = Headers()
        for name, value in (headers.items() if isinstance(headers, dict) else headers):
            given[name] = value  # (Headers appends: a repeated header is two values)
        connection = SimpleNamespace(remote_address=(peer, 50000), request=SimpleNamespace(path="/", headers=given))
        return SimpleNamespace(_websock_server=SimpleNamespace(_live_connections={7: connection})), SimpleNamespace(client_id=7)

    trusted = check_proxies(["127.0.0.1", "172.28.0.0/24"])
    assert peer_of(*server("127.0.0.1", {"X-Real-IP": "10.1.2.3"}), trusted) == "10.1.2.3"
    assert peer_of(*server("172.28.0.2", {"X-Real-IP": "10.1.2.4"}), trusted) == "10.1.2.4"
    assert peer_of(*server("::ffff:127.0.0.1", {"X-Real-IP": "10.1.2.5"}), trusted) == "10.1.2.5"
    assert peer_of(*server("10.9.9.9", {"X-Real-IP": "10.1.2.3"}), trusted) == "10.9.9.9"  # not a proxy: its own address
    assert peer_of(*server("127.0.0.1", {"X-Real-IP": "not an address"}), trusted) == "127.0.0.1"
    assert peer_of(*server("127.0.0.1", {"X-Real-IP": "10.1.2.3"})) == "127.0.0.1"  # no proxy trusted
    assert peer_of(*server("127.0.0.1", {"x-real-ip": " 10.1.2.6 "}), trusted) == "10.1.2.6"  # any case, trimmed
    two = [("X-Real-IP", "10.1.2.3"), ("X-Real-IP", "10.1.2.4")]  # a proxy that appended to a browser's: not taken
    assert peer_of(*server("127.0.0.1", two), trusted) == "127.0.0.1"
    assert peer_of(*server("127.0.0.1", {}), trusted) == "127.0.0.1"
    assert peer_of(*server("10.0.0.9", {"X-Real-IP": "10.1.2.7"}), check_proxies(["::ffff:10.0.0.9"])) == "10.1.2.7"
    with pytest.raises(ValueError, match="--trusted-proxy: expected the proxy's IP address or network"):
        check_proxies(["proxy.example"])
