"""The tsmc-lab server: viser, one :class:`Session` per browser tab, the checks of the address
to bind. The command line is :mod:`app.ui.server.cli`."""
from __future__ import annotations

import contextlib
import hmac
import os
import shutil
import tempfile
import threading
import time
import traceback
import warnings
from collections.abc import Sequence
from typing import Any

import rich
import viser

from ...core import ROBOT_NAMES, local_client, make_executor, robot_spec
from ..web.bind import check_bind
from ..web.guard import Policy, decide, install
from ..web.links import (check_proxies, check_token, code_from_path, is_loopback, local_addresses, page_url, parse_origin, peer_of,
                         request_of)
from ..web.page import TEACHER_PARAM, on_visibility, teacher_of, window_of
from ..views.scene import shared_urdf
from ..jobs.classroom import Classroom
from ..jobs.scheduler import Scheduler
from ..tab.session import Session


CLOSED_CONNECTION = r"Queued a \w+ on a closed connection"


def quiet_closed_connections() -> None:
    """Silence viser's "Queued a … on a closed connection" UserWarning (only that one).

    viser warns once per client when a message is queued for a tab that has disconnected.
    Here that happens in normal use: a tab closes while its Session is being built, while a
    run of it finishes, or between two animation frames, before ``_disconnect`` has closed
    the Session. The messages are dropped, which is what we want; the warning would only
    teach the people watching the console to ignore warnings.
    """
    warnings.filterwarnings("ignore", message=CLOSED_CONNECTION, category=UserWarning)


class Tabs:
    """The sessions of the open tabs, safe against any order of connect and disconnect.

    viser runs the connect and disconnect callbacks of a tab on its thread pool, so they may
    run at the same time or in either order, and building a Session takes 0.1 s to 1 s. A tab
    that closed while its Session was being built used to keep that Session (and its 30 fps
    animation thread) for good. Here each tab id is in one of three states: being built
    (in ``building``, its value True once the disconnect came: the new Session is closed as
    soon as it is built), open (in ``sessions``), or gone before its connect ran (in
    ``_gone``: the connect then builds nothing). After :meth:`close_all` nothing is built.
    """

    def __init__(self) -> None:
        self.sessions: dict[int, Session] = {}
        self.building: dict[int, bool] = {}
        self._gone: set[int] = set()
        self._closed = False
        self._lock = threading.Lock()

    def begin(self, tab: int) -> bool:
        """A connect arrived: True if a Session should be built for ``tab``."""
        with self._lock:
            if self._closed or tab in self._gone:
                self._gone.discard(tab)
                return False
            self.building[tab] = False
            return True

    def built(self, tab: int, session: Session | None) -> bool:
        """The Session of ``tab`` is built (None: its build failed). True if it is kept;
        False if the tab closed meanwhile, and the caller must close ``session``."""
        with self._lock:
            gone = self.building.pop(tab, True)
            if session is not None and not gone:
                self.sessions[tab] = session
                return True
            return False

    def end(self, tab: int) -> Session | None:
        """A disconnect arrived: the Session to close now, if ``tab`` has one."""
        with self._lock:
            session = self.sessions.pop(tab, None)
            if session is None:
                if tab in self.building:
                    self.building[tab] = True
                else:
                    self._gone.add(tab)
            return session

    def close_all(self) -> list[Session]:
        """Stop building and hand over every open Session (to close)."""
        with self._lock:
            self._closed = True
            for tab in self.building:
                self.building[tab] = True
            sessions, self.sessions = list(self.sessions.values()), {}
            return sessions


CLOSE_WAIT = 3.0  # s a stop waits for the open tabs' sessions, closing all at once


def close_sessions(sessions: Sequence[Session], wait: float = CLOSE_WAIT) -> int:
    """Close ``sessions`` all at once, each in a thread of its own, and wait at most ``wait`` s
    for them together (a session's close joins its threads, up to seconds each under load: one by
    one, six tabs took most of docker stop's grace). A close that raises is printed; one still
    going after ``wait`` ends with the process (its threads are daemons). Returns how many closed."""
    def close(session: Session) -> None:
        try:
            session.close()
        except Exception:
            traceback.print_exc()

    threads = [threading.Thread(target=close, args=(s,), name=f"close-tab-{i}", daemon=True) for i, s in enumerate(sessions)]
    for t in threads:
        t.start()
    end = time.monotonic() + wait
    for t in threads:
        t.join(max(0.0, end - time.monotonic()))
    return sum(not t.is_alive() for t in threads)


class App:
    """The viser server and the sessions of the connected tabs."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8080, scheduler_address: str | None = None, *,
                 workers: str | None = None, public_url: str | None = None, token: str | None = None,
                 allow_origins: Sequence[str] = (), teacher_token: str | None = None, trusted_proxies: Sequence[str] = ()):
        """``scheduler_address``: a dask scheduler (``tcp://host:8786``) whose cluster runs every
        simulation, gain maps and robustness studies included; ``workers``: ``N`` child
        processes of this server, or ``local:N``, a LocalCluster of N dask workers (default:
        one child process per core, and studies on a LocalCluster started on the first study);
        see :mod:`app.core.run.executors`. ``public_url``: the address students use
        (``http(s)://host[:port]``, e.g. behind a proxy); share links carry it. ``token``: the
        secret every request must carry (see :mod:`app.ui.web.guard`). ``allow_origins``: other
        web origins whose pages may connect. ``teacher_token``: the secret of the teacher's address
        (:meth:`teacher_url`; None: no tab is the teacher's, :mod:`app.ui.jobs.classroom`).
        ``trusted_proxies``: the reverse proxies (IP addresses) whose word on a tab's address is
        taken, for the long jobs' cap per address (:func:`app.ui.web.links.peer_of`). ValueError for a bad URL, token or workers, OSError
        if the address cannot be bound or the dask scheduler cannot be reached."""
        self.public = parse_origin(public_url) if public_url else None
        self.token = check_token(token) if token is not None else None
        self.teacher_token = check_token(teacher_token, "--teacher-token") if teacher_token is not None else None
        allowed = tuple(parse_origin(o, "--allow-origin") for o in allow_origins)
        self.trusted_proxies = check_proxies(trusted_proxies)
        check_bind(host, port)
        quiet_closed_connections()
        # dask's workers write spill files and locks; by default to /tmp/dask-scratch-space,
        # shared with every other dask user of the machine and left behind. Ours go here and
        # are removed by stop().
        self.scratch = tempfile.mkdtemp(prefix="tsmc-lab-")
        try:
            self.executor = make_executor(scheduler_address, workers, local_directory=self.scratch)
        except BaseException:
            shutil.rmtree(self.scratch, ignore_errors=True)
            raise
        try:
            with rich.get_console().capture():  # viser's banner: http://localhost:PORT for 0.0.0.0, no token
                self.server = viser.ViserServer(host=host, port=port, label="tsmc-lab", verbose=False)
            real = self.server.get_port()
            if port != 0 and real != port:  # viser silently moves on when a port is busy
                self.server.stop()
                raise OSError(f"port {port} on {host} is already in use (viser offered {real}); pick another with --port")
            self.host, self.port = host, real
            self.policy = Policy(port=real, loopback=is_loopback(host), token=self.token, public=self.public, allowed=allowed)
            self.stopping = threading.Event()  # set by stop(): the gate answers 503 to every new request
            try:
                install(self.server, self.policy, self.stopping)
            except RuntimeError:
                self.server.stop()
                raise
        except BaseException:
            self.executor.close()
            shutil.rmtree(self.scratch, ignore_errors=True)
            raise
        self.tabs = Tabs()
        # the pages' visibility reports (app.ui.web.page), per tab id: kept from before its session is built
        self._hidden: dict[int, bool] = {}
        self._hidden_lock = threading.Lock()
        on_visibility(self.server, self._visibility)
        # one simulation per core (or per worker thread of the dask cluster), shared by every tab
        self.scheduler = Scheduler(executor=self.executor)
        self.classroom = Classroom(self.scheduler)
        self.scheduler_address = scheduler_address
        self._dask = None
        self._dask_lock = threading.Lock()
        self.server.gui.configure_theme(control_width="large", dark_mode=False, show_logo=False)
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)
        # parse every robot's display URDF now, in the background: the first switch to a meshed
        # arm then costs ≈ 0.1 s instead of up to 0.8 s
        self.warmup = threading.Thread(target=lambda: [shared_urdf(robot_spec(r)) for r in ROBOT_NAMES], name="urdf-warmup", daemon=True)
        self.warmup.start()

    @property
    def url(self) -> str:
        """An address that opens the app from this machine (with the token, if any)."""
        return local_addresses(self.host, self.port, self.token)[-1]

    def addresses(self) -> list[str]:
        """The addresses to tell people: the public URL first, then this machine's own."""
        public = [page_url(self.public, self.token)] if self.public else []
        return public + [a for a in local_addresses(self.host, self.port, self.token) if a not in public]

    def teacher_url(self) -> str | None:
        """The teacher's address (the app's address with ``teacher=T``), or None without a teacher token."""
        if self.teacher_token is None:
            return None
        url = self.addresses()[0]
        return url + ("&" if "?" in url else "?") + f"{TEACHER_PARAM}={self.teacher_token}"

    @property
    def sessions(self) -> dict[int, Session]:
        """The open tabs' sessions by client id (read-only use)."""
        return self.tabs.sessions

    def _connect(self, client: viser.ClientHandle) -> None:
        tab = client.client_id
        if not self.tabs.begin(tab):
            return
        session = None
        try:
            request = request_of(self.server, client)
            if request is not None and decide(self.policy, request.path, request.headers) is not None:
                return  # connected before install() took effect, and it would have been refused
            path = request.path if request is not None else "/"
            host = request.headers.get("Host") if request is not None else None
            page = page_url(self.public or host or f"127.0.0.1:{self.port}", self.token)
            sent = teacher_of(path)
            teacher = bool(self.teacher_token and sent and hmac.compare_digest(sent.encode(), self.teacher_token.encode()))
            session = Session(client, scheduler=self.scheduler, host=page, preset_code=code_from_path(path),
                              study_client=self.study_client, window=window_of(path), owner=peer_of(self.server, client, self.trusted_proxies),
                              classroom=self.classroom, teacher=teacher)
            if sent and not teacher:
                session.classroom.not_teacher()
        except Exception:  # the half-built Session closed itself (its threads ended): say so, serve on
            traceback.print_exc()
            with contextlib.suppress(Exception):  # the client may be gone
                client.add_notification("This tab could not be opened", "an error on the server (it is in the "
                                        "server's log); reload the page", color="red", with_close_button=True)
        finally:
            if self.tabs.built(tab, session):
                with self._hidden_lock:  # a report that came while it was built (a tab opened in the background)
                    if self._hidden.get(tab):
                        session.set_hidden(True)
            elif session is not None:
                session.close()

    def _visibility(self, tab: int, hidden: bool) -> None:
        """A page's visibility report (on viser's event loop): kept for the tab, and told to its
        session if it has one; under one lock with :meth:`_connect`'s look, so that the last report
        is the one a session keeps."""
        with self._hidden_lock:
            self._hidden[tab] = hidden
            session = self.tabs.sessions.get(tab)
            if session is not None:
                session.set_hidden(hidden)

    def study_client(self) -> Any:
        """The dask client of robustness studies (shared by every tab): the executor's, when
        simulations run on dask; else a LocalCluster made on first use."""
        client = self.executor.study_client()
        if client is not None:
            return client
        with self._dask_lock:
            if self._dask is None:
                self._dask = local_client(os.cpu_count() or 1, local_directory=self.scratch)
            return self._dask

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._hidden_lock:
            self._hidden.pop(client.client_id, None)
        session = self.tabs.end(client.client_id)
        if session is not None:
            session.close()

    def stop(self) -> None:
        """Stop accepting (every new request gets 503, no tab is built), close every session at
        once (:func:`close_sessions`), then the worker pool, the executor and the dask client (and
        its LocalCluster), then the server, and remove the scratch directory (the last two even if
        a close fails). Each wait is bounded, so that a stop under load ends well inside
        ``docker stop``'s 10 s grace (issue 25: closed one by one while the websocket kept
        serving, six tabs took 30 s)."""
        self.stopping.set()
        try:
            close_sessions(self.tabs.close_all())
            self.classroom.close()
            self.scheduler.close()
            self.executor.close()
            if self._dask is not None:
                cluster = getattr(self._dask, "cluster", None)
                self._dask.close()
                if cluster is not None:
                    cluster.close()
        finally:
            self.server.stop()
            shutil.rmtree(self.scratch, ignore_errors=True)
