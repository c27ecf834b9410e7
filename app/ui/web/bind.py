"""The address to bind, checked before anything else: ``python -m app`` checks it before it
imports the server and the core (seconds; tens of seconds on a busy machine), so a taken port or
an address this machine does not have is said at once (issue 35: only after 5 s). Imports nothing
of the UI and nothing heavy."""
from __future__ import annotations

import errno
import socket


def check_bind(host: str, port: int) -> None:
    """Raise OSError with a message a user can act on if ``host:port`` cannot be bound.

    Binds a throw-away socket the way asyncio (and so viser) will: every address ``host``
    resolves to, with SO_REUSEADDR, so a port left in TIME_WAIT by a server stopped a moment
    ago counts as free (without it a restart within ~60 s was refused as "in use"). Each
    kind of failure gets its own message: an unknown host name, an address this machine
    does not have, a privileged port and a port in use are different mistakes.
    """
    if not 0 <= port <= 65535:
        raise ValueError(f"port: must be 0 to 65535, got {port}")
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except socket.gaierror as exc:
        raise OSError(f"cannot bind {host!r}: unknown host ({exc.strerror}); give an address of this machine, e.g. --host 127.0.0.1") from exc
    for family, kind, proto, _name, address in infos:
        with socket.socket(family, kind, proto) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            if family == socket.AF_INET6:
                s.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_V6ONLY, 1)  # as asyncio does
            try:
                s.bind(address)
            except OSError as exc:
                raise OSError(bind_error(host, port, exc)) from exc


def bind_error(host: str, port: int, exc: OSError) -> str:
    """The message for a failed bind of ``host:port``."""
    if exc.errno == errno.EADDRINUSE:
        return f"port {port} on {host} is already in use; pick another with --port"
    if exc.errno == errno.EADDRNOTAVAIL:
        return f"cannot bind {host}: not an address of this machine; use 127.0.0.1, 0.0.0.0 or one of its own addresses"
    if exc.errno == errno.EACCES:
        return f"cannot bind port {port} on {host}: permission denied (ports below 1024 need privileges); pick another with --port"
    return f"cannot bind {host}:{port}: {exc.strerror or exc}"
