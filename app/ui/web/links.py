"""Addresses: the public URL, the addresses to print at start, share links that carry a preset.

viser's page connects its websocket to the page URL without its query (http → ws, https →
wss), or to the URL given in its ``?websocket=`` parameter. A share link therefore reads
``http://HOST/?websocket=ws://HOST/preset/CODE``: the page loads as usual and the websocket
request's path carries the preset code. With an access token (:mod:`app.ui.web.guard`) both parts
carry it: ``http://HOST/?token=T&websocket=ws://HOST/preset/CODE?token=T``. Behind a TLS proxy
(``--public-url https://…``) the websocket part is ``wss://``.

:func:`request_of` is the one place that reaches into viser's internals for a tab's websocket
request (path and headers); it returns None if they change, and ``tests/test_presets.py`` /
``tests/test_guard.py`` fail loudly in that case.
"""
from __future__ import annotations

import ipaddress
import re
import socket
import urllib.parse
from dataclasses import dataclass
from typing import Any, Sequence

PREFIX = "/preset/"
# characters of a request's path and query (what follows the host) the server reads; a longer one
# is answered 414 (app.ui.web.guard), and a share link that would be longer is not made
MAX_PATH = 8192
TOKEN = re.compile(r"[A-Za-z0-9._~-]{8,256}")  # URL-safe as is: viser rewrites its URL unescaped
_HOSTNAME = re.compile(r"(?=.{1,253}$)[A-Za-z0-9](?:[A-Za-z0-9-]{0,61}[A-Za-z0-9])?(?:\.[A-Za-z0-9](?:[A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*\.?")
DEFAULT_PORTS = {"http": 80, "https": 443}
WILDCARDS = ("0.0.0.0", "", "::")
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "::1")


@dataclass(frozen=True)
class Origin:
    """``scheme://host[:port]`` of a web page (no path): the public URL, an allowed origin."""

    scheme: str  # "http" or "https"
    host: str  # lower case; an IPv6 address without brackets
    port: int  # explicit or the scheme's default

    @property
    def netloc(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return host if self.port == DEFAULT_PORTS[self.scheme] else f"{host}:{self.port}"

    @property
    def ws_scheme(self) -> str:
        return "wss" if self.scheme == "https" else "ws"

    def __str__(self) -> str:
        return f"{self.scheme}://{self.netloc}"


def valid_host(host: str) -> bool:
    """A DNS name or an IP address (IPv6 without brackets)."""
    try:
        ipaddress.ip_address(host)
        return True
    except ValueError:
        return bool(_HOSTNAME.fullmatch(host)) and not host.replace(".", "").isdigit()


def parse_origin(text: str, what: str = "--public-url") -> Origin:
    """``http(s)://host[:port]`` with nothing else (a trailing ``/`` is allowed); ValueError
    naming ``what`` otherwise. tsmc-lab is served at the root of its host, so a path, a query,
    a fragment or user info are mistakes (or tricks), not something to carry along."""
    example = "e.g. http://10.0.0.5:8080 or https://lab.example.org"
    try:
        parts = urllib.parse.urlsplit(text.strip())
        port = parts.port
    except ValueError as exc:  # a bad port, unbalanced brackets
        raise ValueError(f"{what}: not a URL ({exc}), got {text!r}; {example}") from None
    if parts.scheme not in DEFAULT_PORTS:
        raise ValueError(f"{what}: the scheme must be http or https, got {text!r}; {example}")
    if parts.username is not None or parts.password is not None or "@" in parts.netloc:
        raise ValueError(f"{what}: no user name or password in the URL, got {text!r}")
    if parts.path not in ("", "/") or parts.query or parts.fragment or text.strip().endswith(("?", "#")):
        raise ValueError(f"{what}: only scheme://host[:port] (tsmc-lab is served at the root), got {text!r}")
    host = (parts.hostname or "").lower()
    if not host or not valid_host(host):
        raise ValueError(f"{what}: not a host name or IP address in {text!r}; {example}")
    if port == 0:
        raise ValueError(f"{what}: port 0 is not a port a browser can open, got {text!r}")
    return Origin(parts.scheme, host, port if port is not None else DEFAULT_PORTS[parts.scheme])


def check_token(token: str, what: str = "--token") -> str:
    """``token`` if it is 8 to 256 URL-safe characters (letters, digits, ``. _ ~ -``)."""
    if not TOKEN.fullmatch(token):
        raise ValueError(f"{what}: the token must be 8 to 256 characters out of A-Z a-z 0-9 . _ ~ - "
                         f"(got {len(token)} characters{'' if token.isascii() else ', not all ASCII'})")
    return token


def page_url(origin: Origin | str, token: str | None = None) -> str:
    """The address to open: ``scheme://netloc/`` (``origin`` an Origin, or ``host[:port]`` for
    http), with ``?token=…`` when the server has a token."""
    base = str(origin) if isinstance(origin, Origin) else f"http://{origin}"
    return f"{base}/?token={token}" if token else f"{base}/"


def share_link(page: str, code: str) -> str:
    """A link that opens preset ``code``. ``page`` is the page's address as :func:`page_url`
    gives it (scheme, host, port, token), or a bare ``host[:port]`` (plain http, no token).
    ValueError if the page's request would carry more than :data:`MAX_PATH` characters after the
    host (the server would answer 414: issue 35)."""
    parts = urllib.parse.urlsplit(page if "://" in page else f"http://{page}")
    ws = "wss" if parts.scheme == "https" else "ws"
    token = urllib.parse.parse_qs(parts.query).get("token", [None])[0]
    path = (f"/?token={token}&websocket={ws}://{parts.netloc}{PREFIX}{code}?token={token}" if token
            else f"/?websocket={ws}://{parts.netloc}{PREFIX}{code}")
    if len(path) > MAX_PATH:
        raise ValueError(f"share link: this case makes a link of {len(path)} characters after the host, more than the "
                         f"{MAX_PATH} a server reads; copy the preset code below, or save a preset file")
    return f"{parts.scheme}://{parts.netloc}{path}"


def code_from_path(path: str) -> str | None:
    """The preset code of a websocket path ``/preset/CODE`` (None for any other path)."""
    path = path.partition("?")[0]
    if path.startswith(PREFIX) and len(path) > len(PREFIX):
        return path[len(PREFIX):]
    return None


def request_of(server: Any, client: Any) -> Any | None:
    """The websocket request of ``client`` (``.path``, ``.headers``), or None if unavailable
    (the tab has gone, or viser's internals changed)."""
    try:
        request = server._websock_server._live_connections[client.client_id].request
    except (AttributeError, KeyError, TypeError):
        return None
    return request if hasattr(request, "path") and hasattr(request, "headers") else None


FORWARDED = "X-Real-IP"  # the header a trusted proxy sets to the address it was asked from (deploy/nginx.conf)


def peer_of(server: Any, client: Any, trusted: Sequence[Any] = ()) -> str | None:
    """The address (IP) ``client``'s websocket comes from, or None if unavailable: who asks, for
    the long jobs' cap per person. Behind a reverse proxy every websocket comes from the proxy,
    so the whole class would share one cap: when the peer is in one of the ``trusted`` networks
    (:func:`check_proxies`, ``--trusted-proxy``), the address is the one the proxy says in :data:`FORWARDED` (the
    proxy sets it, overwriting whatever the browser sent). From any other peer the header is
    not read: a student cannot name another address to escape the cap."""
    try:
        address = server._websock_server._live_connections[client.client_id].remote_address
    except (AttributeError, KeyError, TypeError):
        return None
    peer = str(address[0]) if isinstance(address, (tuple, list)) and address else None
    if peer is not None and _trusted(peer, trusted):
        request = request_of(server, client)
        said = request.headers.get_all(FORWARDED) if request is not None and hasattr(request.headers, "get_all") else []
        if len(said) == 1 and (forwarded := _normal_ip(said[0])):  # (none, or several: the proxy's own address)
            return forwarded
    return peer


def check_proxies(addresses: Sequence[str]) -> tuple[Any, ...]:
    """``--trusted-proxy`` values: IP addresses or networks (``172.28.0.2``, ``10.0.0.0/8``), as
    :mod:`ipaddress` networks (ValueError naming one that is neither)."""
    out = []
    for a in addresses:
        try:
            network = ipaddress.ip_network(a.strip(), strict=False)
            mapped = getattr(network.network_address, "ipv4_mapped", None)
            if mapped is not None and network.prefixlen >= 96:  # ::ffff:a.b.c.d is a.b.c.d (as peers are read)
                network = ipaddress.ip_network(f"{mapped}/{network.prefixlen - 96}")
            out.append(network)
        except ValueError:
            raise ValueError(f"--trusted-proxy: expected the proxy's IP address or network (e.g. 127.0.0.1, "
                             f"172.28.0.0/24), got {a!r}") from None
    return tuple(out)


def _trusted(peer: str, trusted: Sequence[Any]) -> bool:
    try:
        address = ipaddress.ip_address(peer.split("%")[0])
    except ValueError:
        return False
    if getattr(address, "ipv4_mapped", None):  # ::ffff:127.0.0.1 from a dual-stack socket
        address = address.ipv4_mapped
    return any(address.version == n.version and address in n for n in trusted)


def _normal_ip(text: str) -> str | None:
    """``text`` as an IP address in its normal form, or None if it is not one."""
    try:
        return str(ipaddress.ip_address(text.strip()))
    except ValueError:
        return None


# ---- the addresses to print ---------------------------------------------------------------------

def _reachable(ip: str) -> bool:
    """An address other machines might use: not loopback, link-local, multicast, unspecified."""
    try:
        a = ipaddress.ip_address(ip.split("%")[0])
    except ValueError:
        return False
    return not (a.is_loopback or a.is_link_local or a.is_multicast or a.is_unspecified)


def lan_addresses(family: int = socket.AF_INET) -> list[str]:
    """This machine's addresses on its networks (IPv4 by default), best guess first.

    Two sources, as Jupyter-like tools do, both without network traffic: the address the
    default route would use (a UDP socket "connected" to a documentation address sends no
    packet; it fails without a route), then the addresses the host name resolves to. Either
    may fail or give only loopback (no network, a host name mapped to 127.0.1.1): then fewer
    or no addresses, never an exception.
    """
    probe = "203.0.113.1" if family == socket.AF_INET else "2001:db8::1"  # RFC 5737 / RFC 3849
    found: list[str] = []
    try:
        with socket.socket(family, socket.SOCK_DGRAM) as s:
            s.connect((probe, 9))
            found.append(s.getsockname()[0])
    except OSError:
        pass
    try:
        found += [info[4][0] for info in socket.getaddrinfo(socket.gethostname(), None, family, socket.SOCK_STREAM)]
    except OSError:  # gaierror included
        pass
    unique: list[str] = []
    for ip in found:
        if _reachable(ip) and ip not in unique:
            unique.append(ip)
    return unique


def local_addresses(bind: str, port: int, token: str | None = None) -> list[str]:
    """The addresses to open for a server bound to ``bind:port``: for a wildcard bind (0.0.0.0
    or ::) each LAN address of this machine, then the loopback one; otherwise the bound one."""
    def url(host: str) -> str:
        return page_url(Origin("http", host, port), token)

    if bind in ("0.0.0.0", ""):
        return [url(ip) for ip in lan_addresses(socket.AF_INET)] + [url("127.0.0.1")]
    if bind == "::":  # asyncio binds :: as IPv6 only (IPV6_V6ONLY)
        return [url(ip) for ip in lan_addresses(socket.AF_INET6)] + [url("::1")]
    return [url(bind.strip("[]").lower())]


def is_loopback(host: str) -> bool:
    """True if every address ``host`` resolves to is a loopback address (127.0.0.0/8, ::1)."""
    try:
        infos = socket.getaddrinfo(host, None, type=socket.SOCK_STREAM)
    except OSError:
        return False
    return bool(infos) and all(ipaddress.ip_address(info[4][0].split("%")[0]).is_loopback for info in infos)
