"""``python -m app``: serve tsmc-lab with viser; one :class:`Session` per browser tab."""
from __future__ import annotations

import argparse
import os
import socket
import sys
import threading
import time

import viser

from ..core.montecarlo import connect, local_client
from ..core.robots import ROBOT_NAMES, robot_spec
from .links import code_from_path, request_of
from .scene import shared_urdf
from .scheduler import Scheduler
from .session import Session


def port_free(host: str, port: int) -> bool:
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


class App:
    """The viser server and the sessions of the connected tabs."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8080, scheduler_address: str | None = None):
        """``scheduler_address``: a dask scheduler for robustness studies (default: a
        LocalCluster with one worker per core, started on the first study)."""
        if port != 0 and not port_free(host, port):
            raise OSError(f"port {port} on {host} is already in use; pick another with --port")
        self.server = viser.ViserServer(host=host, port=port, label="tsmc-lab", verbose=False)
        real = self.server.get_port()
        if port != 0 and real != port:  # viser silently moves on when a port is busy
            self.server.stop()
            raise OSError(f"port {port} on {host} is already in use (viser offered {real}); pick another with --port")
        self.host, self.port = host, real
        self.sessions: dict[int, Session] = {}
        self.scheduler = Scheduler()  # one simulation per core, shared by every tab
        self.scheduler_address = scheduler_address
        self._dask = None
        self._dask_lock = threading.Lock()
        self._lock = threading.Lock()
        self.server.gui.configure_theme(control_width="large", dark_mode=False, show_logo=False)
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)
        # parse every robot's display URDF now, in the background: the first switch to a meshed
        # arm then costs ≈ 0.1 s instead of up to 0.8 s
        self.warmup = threading.Thread(target=lambda: [shared_urdf(robot_spec(r)) for r in ROBOT_NAMES], name="urdf-warmup", daemon=True)
        self.warmup.start()

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    def _connect(self, client: viser.ClientHandle) -> None:
        request = request_of(self.server, client)
        path, host = request if request is not None else ("/", f"{self.host}:{self.port}")
        session = Session(client, scheduler=self.scheduler, host=host or f"{self.host}:{self.port}",
                          preset_code=code_from_path(path), study_client=self.study_client)
        with self._lock:
            self.sessions[client.client_id] = session

    def study_client(self):
        """The dask client of robustness studies, made on first use (shared by every tab)."""
        with self._dask_lock:
            if self._dask is None:
                self._dask = connect(self.scheduler_address) if self.scheduler_address else local_client(os.cpu_count() or 1)
            return self._dask

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            session = self.sessions.pop(client.client_id, None)
        if session is not None:
            session.close()

    def stop(self) -> None:
        with self._lock:
            sessions, self.sessions = list(self.sessions.values()), {}
        for s in sessions:
            s.close()
        self.scheduler.close()
        if self._dask is not None:
            cluster = getattr(self._dask, "cluster", None)
            self._dask.close()
            if cluster is not None:
                cluster.close()
        self.server.stop()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m app", description="tsmc-lab: tune a TSM controller on robot arms in the browser")
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1; 0.0.0.0 in Docker)")
    parser.add_argument("--port", type=int, default=8080, help="port (default 8080; fails if taken)")
    parser.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="dask scheduler for robustness studies (default: a LocalCluster)")
    args = parser.parse_args(argv)
    if args.scheduler and not args.scheduler.startswith(("tcp://", "tls://")):
        print(f"error: --scheduler: expected tcp://host:port, got {args.scheduler!r}", file=sys.stderr)
        return 2
    try:
        app = App(args.host, args.port, args.scheduler)
    except OSError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"tsmc-lab is running: open {app.url} in a browser (Ctrl+C to stop)", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        app.stop()
    return 0
