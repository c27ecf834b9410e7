"""The gate in front of every HTTP request and websocket handshake of the server.

The checks, in this order (the first that fails answers; :func:`decide` is a pure function of
the request, so each is tested without a server):

0. A path (with its query) over :data:`~app.ui.web.links.MAX_PATH` characters answers 414 and
   says how long it was (issue 35: a share link over 8 KB failed at the handshake without a word:
   websockets reads request lines of at most 8192 bytes and closes the connection on a longer
   one; :func:`install` lets it read a request line of up to :data:`REQUEST_LINE` bytes, so that
   the answer can be given).
1. ``GET /healthz`` answers 200 ``ok`` (Docker's HEALTHCHECK; it tells nothing else).
2. The Host header must be one ``host[:port]``. When the server is bound to a loopback address
   it must name loopback (127.0.0.1, localhost, [::1]), the public URL's host or an allowed
   origin's host: a page on ``evil.example`` whose name is made to resolve to 127.0.0.1
   ("DNS rebinding") sends ``Host: evil.example`` and is refused.
3. An Origin header, when there is one (browsers send it with every websocket handshake), must
   be the page's own origin (the Host header's host and port), a loopback origin on our port,
   the public URL's origin, or one given with ``--allow-origin``. Otherwise any web site the
   user visits could open sessions on the user's server (cross-site websocket hijacking).
4. With a token, the request must carry it: ``?token=…`` in the URL (the printed address, share
   links) or the cookie set by the answer to such a URL. viser's page builds its websocket URL
   from the page URL *without the query*, so a plain page's websocket brings the token as that
   cookie (HttpOnly, SameSite=Strict, one name per port); a share link's websocket URL carries
   it in its own query as well. Tokens are compared with :func:`hmac.compare_digest`.

Every answer except the websocket upgrade carries security headers: a Content-Security-Policy
suited to viser's page (its one inline loader script decompresses the app into an inline module
script and a style element, runs WebAssembly, starts a web worker from a blob: URL and loads
data:/blob: images and fonts; ``tests/test_guard.py`` loads it in Chromium and fails on any
violation), ``frame-ancestors 'none'`` and ``X-Frame-Options: DENY``, ``nosniff``, and
``Referrer-Policy: no-referrer`` (the URL may hold the token).

:func:`install` is the one place that reaches into viser's internals for this.
"""
from __future__ import annotations

import gc
import hmac
import http
import re
import threading
import urllib.parse
from dataclasses import dataclass
from typing import Any

from .links import DEFAULT_PORTS, LOOPBACK_NAMES, MAX_PATH, Origin, parse_origin, valid_host
from .page import patch_page

CSP = "; ".join((
    "default-src 'self'",
    "script-src 'self' 'unsafe-inline' 'wasm-unsafe-eval' blob:",  # the loader builds an inline module script
    "style-src 'self' 'unsafe-inline'",  # the loader's style element; Mantine's inline styles
    "img-src 'self' data: blob:",
    "font-src 'self' data:",
    "connect-src 'self' data: blob:",  # 'self' includes ws(s):// to this host (CSP level 3)
    "worker-src 'self' blob:",
    "object-src 'none'",
    "base-uri 'none'",
    "form-action 'none'",
    "frame-ancestors 'none'",
))
# The largest message a tab's page sends is a part of an uploaded file: viser's upload button
# cuts files into 512 KiB parts (its UploadButton.tsx); a preset is at most MAX_JSON = 16 KiB.
# viser lets every websocket message be 50 MB, and buffers each before looking at it: six raw
# connections sending 49 MB each cost the server +524 MB (issue 25). Ours may be 1 MiB.
MAX_MESSAGE = 2**20  # bytes of one incoming websocket message; a bigger one closes its connection (1009)
# A stopping server closes every websocket; a tab that does not read (a stalled or hostile client)
# answers no closing handshake, and websockets waits 10 s for it by default: longer than
# docker stop's whole grace. Ours wait 1 s, then the connection is dropped.
CLOSE_TIMEOUT = 1.0  # s
SECURITY_HEADERS = (
    ("Content-Security-Policy", CSP),
    ("X-Frame-Options", "DENY"),
    ("X-Content-Type-Options", "nosniff"),
    ("Referrer-Policy", "no-referrer"),
)
HEALTH = "/healthz"
# bytes of a request line websockets reads (its own limit, for every line, is 8192): a longer path
# than MAX_PATH is then answered 414, not dropped; a line longer than this is still dropped unread
REQUEST_LINE = 2**16
_HOST = re.compile(r"\[(?P<v6>[0-9A-Fa-f:.]+)\](?::(?P<p6>\d{1,5}))?|(?P<name>[^\[\]:/@\s]+)(?::(?P<port>\d{1,5}))?")


@dataclass(frozen=True)
class Policy:
    """What the server accepts. ``port``: the port it listens on; ``loopback``: bound to a
    loopback address (so the Host header must name loopback, see the module docstring)."""

    port: int
    loopback: bool = True
    token: str | None = None
    public: Origin | None = None
    allowed: tuple[Origin, ...] = ()


@dataclass(frozen=True)
class Answer:
    """An answer given instead of viser's (a refusal, or the health check)."""

    status: http.HTTPStatus
    text: str


def split_host(value: str) -> tuple[str, int | None] | None:
    """(host in lower case, port or None) of a Host header; None if it is not ``host[:port]``."""
    m = _HOST.fullmatch(value.strip())
    if m is None:
        return None
    host = (m["v6"] or m["name"]).lower()
    port = m["p6"] or m["port"]
    if not valid_host(host) or (port is not None and not 0 < int(port) <= 65535):
        return None
    return host, int(port) if port is not None else None


def cookie_name(host_port: int | None) -> str:
    """The token cookie's name for the port the browser uses (cookies do not tell ports apart:
    two servers on one machine with different tokens would overwrite one cookie)."""
    return f"tsmc-lab-token-{host_port}" if host_port is not None else "tsmc-lab-token"


def _cookies(headers: Any, name: str) -> list[str]:
    values = []
    for line in headers.get_all("Cookie"):
        for pair in line.split(";"):
            key, eq, value = pair.strip().partition("=")
            if eq and key == name:
                values.append(value.strip().strip('"'))
    return values


def _query_tokens(path: str) -> list[str]:
    return urllib.parse.parse_qs(urllib.parse.urlsplit(path).query).get("token", [])


def _matches(token: str, candidates: list[str]) -> bool:
    return any(hmac.compare_digest(c.encode(), token.encode()) for c in candidates)


def _origin_allowed(policy: Policy, text: str, host: str, host_port: int | None) -> bool:
    try:
        origin = parse_origin(text, "Origin")  # "null" (a file, a sandbox) is refused here
    except ValueError:
        return False
    if (origin.host, origin.port) == (host, host_port if host_port is not None else DEFAULT_PORTS[origin.scheme]):
        return True  # the page's own origin
    if origin.host in LOOPBACK_NAMES and origin.port == policy.port:
        return True
    return origin == policy.public or origin in policy.allowed


def decide(policy: Policy, path: str, headers: Any) -> Answer | None:
    """The answer to give instead of viser's, or None to let viser serve the request.
    ``headers``: a :class:`websockets.datastructures.Headers`."""
    if len(path) > MAX_PATH:
        return Answer(http.HTTPStatus.REQUEST_URI_TOO_LONG, f"The address is too long: {len(path)} characters after the "
                      f"host, at most {MAX_PATH}. A share link that long cannot be opened: paste its preset code into "
                      "the app (Presets, sharing, downloads) or load the case from a preset file.\n")
    if path.partition("?")[0] == HEALTH and not headers.get_all("Upgrade"):
        return Answer(http.HTTPStatus.OK, "ok\n")
    hosts = headers.get_all("Host")
    parsed = split_host(hosts[0]) if len(hosts) == 1 else None
    if parsed is None:
        return Answer(http.HTTPStatus.BAD_REQUEST, "Bad request: expected one Host header host[:port].\n")
    host, host_port = parsed
    if policy.loopback:
        names = {*LOOPBACK_NAMES, *(o.host for o in (policy.public, *policy.allowed) if o is not None)}
        if host.rstrip(".") not in names:
            return Answer(http.HTTPStatus.FORBIDDEN, f"Host {host!r} is not allowed: this tsmc-lab listens on loopback only; "
                          f"open http://127.0.0.1:{policy.port}/ (or start it with --public-url).\n")
    origins = headers.get_all("Origin")
    if origins and (len(origins) > 1 or not _origin_allowed(policy, origins[0], host, host_port)):
        return Answer(http.HTTPStatus.FORBIDDEN, f"Origin {origins[0]!r} is not allowed: tsmc-lab accepts its own pages only "
                      "(start it with --allow-origin ORIGIN to allow another site).\n")
    if policy.token and not _matches(policy.token, _query_tokens(path) + _cookies(headers, cookie_name(host_port))):
        return Answer(http.HTTPStatus.FORBIDDEN, "This tsmc-lab needs its access token: open the address the server "
                      "printed at start (it ends in /?token=...), or a share link made in the app.\n")
    return None


def response_headers(policy: Policy, path: str, headers: Any, status: int) -> list[tuple[str, str]]:
    """Headers to add to an answer with ``status``: the security headers (not on the websocket
    upgrade), and the token cookie when a page was asked for with the right ``?token=``."""
    if status == http.HTTPStatus.SWITCHING_PROTOCOLS:
        return []
    out = list(SECURITY_HEADERS)
    parsed = split_host(headers.get_all("Host")[0]) if len(headers.get_all("Host")) == 1 else None
    if policy.token and status == http.HTTPStatus.OK and parsed is not None and _matches(policy.token, _query_tokens(path)):
        host, host_port = parsed
        secure = policy.public is not None and policy.public.scheme == "https" and host == policy.public.host
        out.append(("Set-Cookie", f"{cookie_name(host_port)}={policy.token}; Path=/; HttpOnly; SameSite=Strict"
                    + ("; Secure" if secure else "")))
    return out


def websockets_server(server: Any) -> Any:
    """The ``websockets.asyncio.server.Server`` that serves viser ``server``'s page and websocket.

    viser 1.1.1 keeps it in a local variable of its serving thread. It is found among the live
    objects as the websockets Server whose connection handler is a closure over this viser
    server's WebsockServer, which is exact and does not depend on the port. RuntimeError if
    there is none (viser changed): :class:`app.ui.server.app.App` then refuses to start rather
    than serve without its checks, and ``tests/test_guard.py`` fails.
    """
    from websockets.asyncio.server import Server

    inner = getattr(server, "_websock_server", None)

    def holds_inner(fn: Any) -> bool:
        for cell in getattr(fn, "__closure__", None) or ():
            try:
                if cell.cell_contents is inner:
                    return True
            except ValueError:  # an empty cell
                pass
        return False

    found = [o for o in gc.get_objects() if isinstance(o, Server) and holds_inner(o.handler)] if inner is not None else []
    if len(found) != 1 or not all(hasattr(found[0], a) for a in ("process_request", "process_response")):
        raise RuntimeError(f"cannot find viser's websockets server (found {len(found)}): viser's internals changed; "
                           "tsmc-lab will not serve without its request checks (see app/ui/web/guard.py)")
    return found[0]


def install(server: Any, policy: Policy, stopping: threading.Event | None = None) -> None:
    """Put :func:`decide` and :func:`response_headers` in front of viser ``server``'s answers.

    websockets calls ``Server.process_request`` for every request (viser's serves the page
    files from it) and ``process_response`` for every answer, reading both attributes anew for
    each connection; wrapping them is the smallest hook. It also caps each connection's incoming
    messages at :data:`MAX_MESSAGE` (viser asks websockets for 50 MB) and its closing handshake at
    :data:`CLOSE_TIMEOUT`, answers 503 to every request once ``stopping`` is set (a stopping
    server accepts no new tab and serves no page), and gives the page its script
    (:func:`app.ui.web.page.patch_page`). Requests that arrive before this runs
    (the server starts listening inside ``viser.ViserServer()``) are checked again by
    ``App._connect`` before a Session is built for them.
    """
    ws_server = websockets_server(server)
    serve = ws_server.process_request
    read_long_request_lines()

    def process_request(connection: Any, request: Any) -> Any:
        # read by the frame parser before each frame, so set before the first: a frame whose
        # header declares more is refused before its payload is read (websockets' PayloadTooBig)
        connection.protocol.max_message_size = MAX_MESSAGE
        connection.close_timeout = CLOSE_TIMEOUT
        if stopping is not None and stopping.is_set():
            return connection.respond(http.HTTPStatus.SERVICE_UNAVAILABLE, "the server is stopping\n")
        answer = decide(policy, request.path, request.headers)
        if answer is not None:
            return connection.respond(answer.status, answer.text)
        response = serve(connection, request) if serve is not None else None
        if response is not None:
            patch_page(response)  # the page gets its script (app.ui.web.page); other answers pass as they are
        return response

    def process_response(connection: Any, request: Any, response: Any) -> None:
        for name, value in response_headers(policy, request.path, request.headers, response.status_code):
            response.headers[name] = value

    ws_server.process_request = process_request
    ws_server.process_response = process_response


def read_long_request_lines() -> None:
    """Let websockets read a request line of up to :data:`REQUEST_LINE` bytes (header lines keep
    its own limit, 8192 bytes each), so that :func:`decide` answers a path over
    :data:`~app.ui.web.links.MAX_PATH` with 414 instead of websockets closing the connection
    without an answer. It wraps ``Request.parse`` (websockets' handshake parser, called anew for
    every connection) to hand the larger limit to its first line alone; once per process."""
    from websockets.http11 import Request

    if getattr(Request.parse, "_tsmc_long_lines", False):
        return
    parse = Request.parse.__func__

    def long_request_line(cls: Any, read_line: Any) -> Any:
        first = True

        def read(limit: int) -> Any:
            nonlocal first
            if first:
                first, limit = False, max(limit, REQUEST_LINE)
            return (yield from read_line(limit))

        return (yield from parse(cls, read))

    long_request_line._tsmc_long_lines = True  # type: ignore[attr-defined]
    Request.parse = classmethod(long_request_line)  # type: ignore[method-assign]
