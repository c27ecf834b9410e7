"""``python -m app``: the command line. Options, the access token, what is printed at start,
and stopping on Ctrl+C or SIGTERM (``docker stop``)."""
from __future__ import annotations

import argparse
import faulthandler
import os
import secrets
import signal
import sys
import threading
import time
from typing import TYPE_CHECKING, Callable

from ..web.bind import check_bind
from ..web.links import check_token, is_loopback

# The server (viser, trimesh, dask) and the core (Pinocchio) are imported in main(), once the
# options are read and the address checked: `--help`, a bad option, a taken port and an address
# this machine does not have are answered at once (a first import of them takes seconds, and tens
# of seconds on a busy machine).
if TYPE_CHECKING:
    from .app import App


def port_number(text: str) -> int:
    """argparse type of ``--port``: an integer 0 to 65535 (0: any free port)."""
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a port number 0 to 65535, got {text!r}") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"expected a port number 0 to 65535, got {port}")
    return port


def workers_spec(text: str) -> str:
    """argparse type of ``--workers``: ``N`` or ``local:N`` (:func:`app.core.run.executors.parse_workers`)."""
    from ...core import parse_workers

    try:
        parse_workers(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("workers: ")) from None
    return text


TOKEN_ENV = "TSMC_LAB_TOKEN"
TEACHER_ENV = "TSMC_LAB_TEACHER_TOKEN"


def parser() -> argparse.ArgumentParser:
    """The options of ``python -m app``."""
    p = argparse.ArgumentParser(prog="python -m app", description="tsmc-lab: tune a TSM controller on robot arms in the browser")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1; 0.0.0.0: every interface, as in Docker)")
    p.add_argument("--port", type=port_number, default=8080, help="port 0 to 65535 (default 8080; fails if taken; 0: any free one)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                       help="a dask scheduler whose cluster runs every simulation, gain maps and studies (tls:// too)")
    where.add_argument("--workers", metavar="N|local:N", type=workers_spec,
                       help="N child processes of this server (default: one per core), or local:N: a LocalCluster of N dask workers")
    p.add_argument("--public-url", metavar="URL", help="the address students open, http(s)://host[:port] (e.g. behind a proxy); share links carry it")
    tokens = p.add_mutually_exclusive_group()
    tokens.add_argument("--token", metavar="SECRET", help=f"require this access token (default: ${TOKEN_ENV}; generated when others can reach the server)")
    tokens.add_argument("--no-token", action="store_true", help="require no token, even when others can reach the server")
    p.add_argument("--teacher-token", metavar="SECRET", help=f"the teacher's secret: a tab opened with the teacher's "
                   f"address pushes cases and runs challenges (default: ${TEACHER_ENV}, else one made for this run)")
    p.add_argument("--allow-origin", metavar="ORIGIN", action="append", default=[], help="also accept websockets from pages of ORIGIN (repeatable)")
    p.add_argument("--trusted-proxy", metavar="IP[/BITS]", action="append", default=[],
                   help="a reverse proxy (address or network) in front of this server (repeatable): its X-Real-IP header names the student, "
                        "for the long jobs' cap per address (deploy/nginx.conf)")
    return p


def choose_token(args: argparse.Namespace, env: dict[str, str]) -> tuple[str | None, bool]:
    """(token, generated). ``--token``, else ``$TSMC_LAB_TOKEN``; without either a random one
    when other machines can reach the server (a non-loopback ``--host`` or a ``--public-url``),
    as Jupyter does, unless ``--no-token``. ValueError naming the source of a bad token."""
    if args.no_token:
        return None, False
    if args.token is not None:
        return check_token(args.token, "--token"), False
    if env.get(TOKEN_ENV):
        return check_token(env[TOKEN_ENV], TOKEN_ENV), False
    if args.public_url or not is_loopback(args.host):
        return secrets.token_urlsafe(24), True
    return None, False


def main(argv: list[str] | None = None) -> int:
    """Run the server until Ctrl+C or SIGTERM; 0 then, 2 for an unusable option or address
    (the message on stderr, no traceback)."""
    args = parser().parse_args(argv)
    if args.scheduler and not args.scheduler.startswith(("tcp://", "tls://")):
        print(f"error: --scheduler: expected tcp://host:port or tls://host:port, got {args.scheduler!r}", file=sys.stderr)
        return 2
    try:
        check_bind(args.host, args.port)  # before the heavy imports (App checks again as it binds)
    except OSError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from ...core import build_kernel_in_background, kernel_info
    from ..web.logs import one_line_handshakes
    from .app import App

    one_line_handshakes()  # a tab closing while it connects: one line, not three tracebacks
    try:
        token, generated = choose_token(args, dict(os.environ))
        kernel = kernel_info()  # which kernel runs use; ValueError for a bad TSMC_LAB_KERNEL
        # a first start compiles the C++ kernel (about a minute) while the Python one serves
        build_kernel_in_background(lambda line: print(line, flush=True))
        teacher = args.teacher_token or os.environ.get(TEACHER_ENV) or secrets.token_urlsafe(18)
        app = App(args.host, args.port, args.scheduler, workers=args.workers, public_url=args.public_url, token=token,
                  allow_origins=args.allow_origin, teacher_token=teacher,
                  trusted_proxies=args.trusted_proxy)
    except (OSError, ValueError, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    serve_until_stopped(app, kernel + "\n" + banner(app, generated))
    return 0


def banner(app: "App", generated: bool) -> str:
    """What ``python -m app`` prints once it serves: the teacher's address (app.ui.jobs.classroom),
    the addresses to open (each with the token), and a word on the token when it was made for this run or when there is none
    although other machines can reach the server."""
    lines = [] if app.teacher_url() is None else [  # (first: the students' addresses end the banner)
        f"The teacher's address (push a case, run a challenge; keep it to yourself): {app.teacher_url()}"]
    lines += ["tsmc-lab is running (Ctrl+C stops it). Open in a browser:"]
    lines += [f"    {a}" for a in app.addresses()]
    if generated:
        lines.append(f"The access token was made for this run; set {TOKEN_ENV} or pass --token to keep one.")
    elif app.token is None and (not app.policy.loopback or app.public is not None):
        lines.append(f"No access token: anyone who can reach port {app.port} can use this server.")
    return "\n".join(lines)


class Stopped(BaseException):
    """Raised in the main thread by the SIGTERM handler (``docker stop``), like
    KeyboardInterrupt for Ctrl+C: a BaseException so no ``except Exception`` swallows it."""


def _on_sigterm(signum: int, _frame: object) -> None:
    raise Stopped(signum)


STOP_NOTE = 5.0  # s: a stop that takes longer says in one line what it still waits for
DOCKER_GRACE = 10.0  # s: docker stop's grace; a stop that takes longer says so (docker would kill it now)
STOP_GRACE = 30.0  # s: a stop that takes longer prints every thread's stack (it hangs: to see what holds it)
WAKE = 0.2  # s: the longest a Ctrl+C or SIGTERM waits for its handler


def _to_stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def still_running() -> str:
    """One line on what a slow stop still waits for: the threads alive besides this one."""
    names = sorted({t.name for t in threading.enumerate() if t is not threading.current_thread() and t.is_alive()
                    and t is not threading.main_thread()})
    return (f"still stopping after {STOP_NOTE:g} s: {len(names)} threads alive ({', '.join(names[:8])}"
            f"{', …' if len(names) > 8 else ''}); a stack dump follows if the stop takes {STOP_GRACE:g} s")


def serve_until_stopped(app: "App", announce: str = "", say: Callable[[str], None] = _to_stderr) -> None:
    """Print ``announce`` (the banner), block until Ctrl+C or SIGTERM, then stop ``app``
    (sessions, workers, dask, server). A stop that takes STOP_NOTE s says so in one line
    (``say``), and again at DOCKER_GRACE s, when ``docker stop`` would kill the container; only
    one that takes STOP_GRACE s, a hang, dumps every thread's stack.

    The SIGTERM handler is in place before the banner, so a SIGTERM sent as soon as the banner
    appears stops the app gracefully too. Without it ``docker stop`` kills the process after its
    grace period instead of letting the worker processes and the dask cluster shut down.
    """
    in_main = threading.current_thread() is threading.main_thread()  # signal.signal needs it
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if in_main else None
    try:
        if announce:
            print(announce, flush=True)
        while True:  # short naps: a signal the kernel gives to another thread (any thread may take a
            time.sleep(WAKE)  # process-directed signal) runs its Python handler only when the main thread wakes
    except (KeyboardInterrupt, Stopped):
        pass
    finally:
        if in_main:
            signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a second `docker stop` waits for this one
        notes = [threading.Timer(STOP_NOTE, lambda: say(still_running())),
                 threading.Timer(DOCKER_GRACE, lambda: say(f"still stopping after {DOCKER_GRACE:g} s, docker stop's grace: "
                                                           "a container would be killed now"))]
        for note in notes:
            note.daemon = True
            note.start()
        faulthandler.dump_traceback_later(STOP_GRACE, exit=False)
        try:
            app.stop()
        finally:
            for note in notes:
                note.cancel()
            faulthandler.cancel_dump_traceback_later()
            if in_main:
                signal.signal(signal.SIGTERM, previous)
