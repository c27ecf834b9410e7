"""The request guard (app/ui/web/guard.py): Host, Origin and token checks, security headers, the
public URL and the share links that carry it; through a running server with a browserless
websocket client, and in Chromium (the page must still work under the CSP)."""
import dataclasses
import http.client
import threading
import time
import urllib.error
import urllib.request

import pytest
from deadlines import DEADLINE
from serving import handshake_status, open_tabs
from test_browser import ARGS, CHROMIUM, wait_for
from websockets.datastructures import Headers

from app.core import paper_scenario
from app.core.scenario.presets import encode
from app.ui.server.cli import main
from app.ui.web.guard import CSP, Policy, decide, response_headers, websockets_server
from app.ui.web.links import MAX_PATH, Origin, check_token, page_url, parse_origin, share_link
from app.ui.server.app import App

TOKEN = "s3cret-token_42"
LAN = Policy(port=8080, loopback=False)
LOCAL = Policy(port=8080, loopback=True)


def h(**fields: str) -> Headers:
    """Request headers; ``Origin_`` etc. spelled with underscores for dashes."""
    return Headers([(k.replace("_", "-"), v) for k, v in fields.items()])


def status(answer) -> int | None:
    return None if answer is None else answer.status


# ---- the URL and token rules --------------------------------------------------------------------

@pytest.mark.parametrize("text, origin, shown", [
    ("http://10.0.0.5:8080", Origin("http", "10.0.0.5", 8080), "http://10.0.0.5:8080"),
    ("HTTPS://Lab.Example.org/", Origin("https", "lab.example.org", 443), "https://lab.example.org"),
    ("https://lab.example.org:443", Origin("https", "lab.example.org", 443), "https://lab.example.org"),
    ("http://[FD00::5]:9000", Origin("http", "fd00::5", 9000), "http://[fd00::5]:9000"),
])
def test_public_urls_that_are_accepted(text, origin, shown):
    assert parse_origin(text) == origin and str(origin) == shown


@pytest.mark.parametrize("text, message", [
    ("ftp://lab.example.org", "scheme must be http or https"),
    ("lab.example.org:8080", "scheme must be http or https"),
    ("https://lab.example.org/tsmc", "only scheme://host"),
    ("https://lab.example.org/?x=1", "only scheme://host"),
    ("https://lab.example.org/#top", "only scheme://host"),
    ("https://lab.example.org/..%2f", "only scheme://host"),
    ("https://user:pw@lab.example.org", "no user name or password"),
    ("http://10.0.0.5:99999", "not a URL"),
    ("http://:8080", "not a host name"),
    ("http://lab example.org", "not a host name"),
    ("http://999.1.1.1", "not a host name"),
])
def test_public_urls_that_are_refused(text, message):
    with pytest.raises(ValueError, match=message) as exc:
        parse_origin(text)
    assert str(exc.value).startswith("--public-url: ")


@pytest.mark.parametrize("token", ["short", "has space in it", "ünïcode-token", "a" * 257, "semi;colon=x"])
def test_bad_tokens_are_refused(token):
    with pytest.raises(ValueError, match="8 to 256 characters"):
        check_token(token)


def test_share_links_carry_scheme_host_and_token():
    assert share_link("example.org:8080", "abc") == "http://example.org:8080/?websocket=ws://example.org:8080/preset/abc"
    page = page_url(parse_origin("https://lab.example.org"), TOKEN)
    assert page == f"https://lab.example.org/?token={TOKEN}"
    assert share_link(page, "abc") == (f"https://lab.example.org/?token={TOKEN}"
                                       f"&websocket=wss://lab.example.org/preset/abc?token={TOKEN}")
    assert share_link(page_url(parse_origin("http://10.0.0.5:9000")), "abc") == \
        "http://10.0.0.5:9000/?websocket=ws://10.0.0.5:9000/preset/abc"


def test_a_share_link_the_server_would_not_read_is_not_made():
    """Issue 35: a link over 8 KB failed at the handshake without a word; the tab says why instead."""
    assert len(share_link("example.org:8080", "a" * (MAX_PATH - 60))) < MAX_PATH + 40
    with pytest.raises(ValueError, match=f"more than the {MAX_PATH} a server reads; copy the preset code"):
        share_link("example.org:8080", "a" * MAX_PATH)


# ---- decide(): one rule at a time ---------------------------------------------------------------

def test_an_over_long_path_is_answered_414_saying_how_long():
    answer = decide(LOCAL, "/" + "a" * 9999, h(Host="127.0.0.1:8080"))
    assert status(answer) == 414 and "10000 characters after the host, at most 8192" in answer.text
    assert status(decide(LOCAL, "/?websocket=" + "a" * (MAX_PATH - 12), h(Host="127.0.0.1:8080"))) is None


def test_a_foreign_origin_is_refused_and_the_pages_own_accepted():
    assert status(decide(LAN, "/", h(Host="10.0.0.5:8080", Origin="http://evil.example"))) == 403
    assert status(decide(LAN, "/", h(Host="10.0.0.5:8080", Origin="http://10.0.0.5:8080"))) is None
    assert status(decide(LAN, "/", h(Host="10.0.0.5:8080", Origin="http://10.0.0.5:8081"))) == 403  # another port
    assert status(decide(LAN, "/", h(Host="10.0.0.5:8080", Origin="null"))) == 403  # a file:// page or sandbox
    assert status(decide(LAN, "/", h(Host="10.0.0.5:8080"))) is None  # no Origin: not a browser page
    two = Headers([("Host", "10.0.0.5:8080"), ("Origin", "http://10.0.0.5:8080"), ("Origin", "http://evil.example")])
    assert status(decide(LAN, "/", two)) == 403


def test_loopback_origins_public_url_and_allowed_origins():
    p = dataclasses.replace(LAN, public=parse_origin("https://lab.example.org"), allowed=(parse_origin("http://tools.example:3000"),))
    for origin in ("http://127.0.0.1:8080", "http://localhost:8080", "http://[::1]:8080", "https://lab.example.org",
                   "http://tools.example:3000"):
        assert status(decide(p, "/", h(Host="10.0.0.5:8080", Origin=origin))) is None, origin
    for origin in ("http://127.0.0.1:9999", "http://lab.example.org", "http://tools.example:3001"):
        assert status(decide(p, "/", h(Host="10.0.0.5:8080", Origin=origin))) == 403, origin


def test_a_loopback_server_refuses_other_host_names():
    """DNS rebinding: evil.example made to resolve to 127.0.0.1 still sends Host: evil.example."""
    assert status(decide(LOCAL, "/", h(Host="evil.example:8080"))) == 403
    assert status(decide(LOCAL, "/", h(Host="evil.example:8080", Origin="http://evil.example:8080"))) == 403
    for host in ("127.0.0.1:8080", "localhost:8080", "[::1]:8080"):
        assert status(decide(LOCAL, "/", h(Host=host))) is None, host
    behind_proxy = dataclasses.replace(LOCAL, public=parse_origin("https://lab.example.org"))
    assert status(decide(behind_proxy, "/", h(Host="lab.example.org"))) is None
    assert status(decide(LAN, "/", h(Host="anything.example:8080"))) is None  # bound to the LAN: any name of it
    for bad in ("", "a b", "x@evil.example", "host:99999", "[zz::1]:80"):
        assert status(decide(LOCAL, "/", h(Host=bad))) == 400, bad
    assert status(decide(LOCAL, "/", Headers())) == 400


def test_the_token_by_query_or_by_cookie():
    p = dataclasses.replace(LOCAL, token=TOKEN)
    host = "127.0.0.1:8080"
    assert status(decide(p, "/", h(Host=host))) == 403
    assert status(decide(p, "/?token=wrong-token-00", h(Host=host))) == 403
    assert status(decide(p, f"/?token={TOKEN}x", h(Host=host))) == 403
    assert status(decide(p, f"/?token={TOKEN}", h(Host=host))) is None
    assert status(decide(p, f"/preset/abc?token={TOKEN}", h(Host=host))) is None
    assert status(decide(p, "/", h(Host=host, Cookie=f"other=1; tsmc-lab-token-8080={TOKEN}"))) is None
    assert status(decide(p, "/", h(Host=host, Cookie=f"tsmc-lab-token-9090={TOKEN}"))) == 403  # another port's cookie
    assert status(decide(p, "/", h(Host=host, Cookie="tsmc-lab-token-8080=wrong-token-00"))) == 403
    assert "needs its access token" in decide(p, "/", h(Host=host)).text


def test_the_health_check_needs_nothing():
    p = dataclasses.replace(LOCAL, token=TOKEN)
    assert decide(p, "/healthz", h(Host="evil.example")).status == 200
    assert status(decide(p, "/healthz", h(Host="127.0.0.1:8080", Upgrade="websocket"))) == 403  # not for websockets


def test_response_headers_and_the_token_cookie():
    p = dataclasses.replace(LAN, token=TOKEN, public=parse_origin("https://lab.example.org"))
    plain = dict(response_headers(p, "/", h(Host="10.0.0.5:8080"), 200))
    assert plain["Content-Security-Policy"] == CSP and "frame-ancestors 'none'" in CSP
    assert plain["X-Frame-Options"] == "DENY" and plain["X-Content-Type-Options"] == "nosniff"
    assert plain["Referrer-Policy"] == "no-referrer" and "Set-Cookie" not in plain
    assert "Content-Security-Policy" in dict(response_headers(p, "/", h(Host="10.0.0.5:8080"), 403))
    assert response_headers(p, "/", h(Host="10.0.0.5:8080"), 101) == []  # the websocket upgrade
    cookie = dict(response_headers(p, f"/?token={TOKEN}", h(Host="10.0.0.5:8080"), 200))["Set-Cookie"]
    assert cookie == f"tsmc-lab-token-8080={TOKEN}; Path=/; HttpOnly; SameSite=Strict"
    secure = dict(response_headers(p, f"/?token={TOKEN}", h(Host="lab.example.org"), 200))["Set-Cookie"]
    assert secure == f"tsmc-lab-token={TOKEN}; Path=/; HttpOnly; SameSite=Strict; Secure"
    assert "Set-Cookie" not in dict(response_headers(p, "/?token=wrong-token-00", h(Host="10.0.0.5:8080"), 200))


# ---- through a running server -------------------------------------------------------------------

@pytest.fixture(scope="module")
def guarded():
    app = App(port=0, token=TOKEN, public_url="https://lab.example.org", allow_origins=["http://tools.example:3000"])
    yield app
    app.stop()


def get(url: str, headers: dict[str, str] | None = None) -> tuple[int, dict[str, str], bytes]:
    try:
        with urllib.request.urlopen(urllib.request.Request(url, headers=headers or {}), timeout=10) as r:
            return r.status, dict(r.headers), r.read()
    except urllib.error.HTTPError as exc:
        return exc.code, dict(exc.headers), exc.read()


def test_the_server_finds_vipers_websockets_server_or_refuses_to_start(monkeypatch):
    """The one reach into viser's internals fails loudly: if viser changes, this test fails
    (first line) and the App does not start without its checks (the rest)."""
    app = App(port=0)
    try:
        assert websockets_server(app.server).process_response is not None  # ours is installed
    finally:
        app.stop()
    with pytest.raises(RuntimeError, match="viser's internals changed"):
        websockets_server(object())

    def missing(_server):
        raise RuntimeError("cannot find viser's websockets server (found 0): viser's internals changed")

    monkeypatch.setattr("app.ui.server.app.install", lambda server, policy, stopping: missing(server))
    assert main(["--port", "0"]) == 2


def test_websocket_handshakes(guarded):
    ws = f"ws://127.0.0.1:{guarded.port}"
    own = {"Origin": f"http://127.0.0.1:{guarded.port}"}
    assert handshake_status(f"{ws}/?token={TOKEN}", own) == 101
    assert handshake_status(f"{ws}/?token={TOKEN}", {"Origin": "http://evil.example"}) == 403
    assert handshake_status(f"{ws}/?token={TOKEN}", {"Origin": "http://tools.example:3000"}) == 101
    assert handshake_status(ws, own) == 403  # no token
    assert handshake_status(f"{ws}/?token=wrong-token-00", own) == 403
    assert handshake_status(ws, {**own, "Cookie": f"tsmc-lab-token-{guarded.port}={TOKEN}"}) == 101
    assert handshake_status(f"{ws}/preset/abc?token={TOKEN}", own) == 101


def test_an_oversized_websocket_message_closes_its_connection_unread(guarded):
    """Issue 25: viser lets a message be 50 MB and buffers it whole (six raw connections × 49 MB:
    +524 MB). A message over MAX_MESSAGE closes its connection with 1009 (message too big) before
    its payload is read; an upload's largest part (512 KiB of a file) still goes through."""
    import asyncio

    import msgspec.msgpack
    from serving import camera_message, subprotocol
    from viser._messages import FileTransferPart
    from websockets.asyncio.client import connect
    from websockets.exceptions import ConnectionClosed

    from app.ui.web.guard import MAX_MESSAGE

    part = FileTransferPart(source_component_uuid=None, transfer_uuid="no-such-transfer", part_index=0, content=b"x" * 2**19)
    part_bytes = msgspec.msgpack.encode(part.as_serializable_dict())

    async def attempt() -> tuple[int | None, bool]:
        url = f"ws://127.0.0.1:{guarded.port}/?token={TOKEN}"
        async with connect(url, subprotocols=[subprotocol()], open_timeout=DEADLINE, max_size=None) as ws:
            await ws.send(camera_message())
            await ws.send(part_bytes)  # an upload's part: accepted (and dropped: no such transfer)
            await asyncio.wait_for(await ws.ping(), DEADLINE)  # answered: the part did not close the connection
            alive = ws.close_code is None
            try:
                await ws.send(b"\0" * (2 * MAX_MESSAGE))
                async with asyncio.timeout(DEADLINE):
                    async for _ in ws:
                        pass
            except ConnectionClosed:
                pass
            return ws.close_code, alive

    code, alive = asyncio.run(attempt())
    assert alive and len(part_bytes) < MAX_MESSAGE
    assert code == 1009


def test_an_over_long_address_gets_a_414_page_and_handshake(guarded):
    """Issue 35: a 10 000-character path got nothing (websockets dropped the connection: its
    request lines are at most 8192 bytes), so did a share link over 8 KB; both get a 414 that
    says why, a page request as a websocket handshake (which the page's script sees)."""
    conn = http.client.HTTPConnection("127.0.0.1", guarded.port, timeout=DEADLINE)
    conn.request("GET", "/" + "a" * 10_000 + f"?token={TOKEN}")
    answer = conn.getresponse()
    assert answer.status == 414 and b"characters after the host, at most 8192" in answer.read()
    conn.close()
    ws = f"ws://127.0.0.1:{guarded.port}/preset/{'a' * 9000}?token={TOKEN}"  # (by hand: share_link would refuse it)
    assert handshake_status(ws, {"Origin": f"http://127.0.0.1:{guarded.port}"}) == 414
    assert handshake_status(f"ws://127.0.0.1:{guarded.port}/?token={TOKEN}", {"Origin": f"http://127.0.0.1:{guarded.port}"}) == 101


def test_page_answers_carry_the_headers(guarded):
    base = f"http://127.0.0.1:{guarded.port}"
    code, headers, body = get(f"{base}/")
    assert code == 403 and b"needs its access token" in body and headers["Content-Security-Policy"] == CSP
    code, headers, body = get(f"{base}/?token={TOKEN}")
    assert code == 200 and b"<html" in body.lower()
    assert headers["X-Frame-Options"] == "DENY" and headers["X-Content-Type-Options"] == "nosniff"
    assert headers["Referrer-Policy"] == "no-referrer" and headers["Content-Security-Policy"] == CSP
    assert headers["Set-Cookie"].startswith(f"tsmc-lab-token-{guarded.port}={TOKEN};")
    assert get(f"{base}/healthz")[0] == 200
    assert get(f"{base}/no-such-file?token={TOKEN}")[:2][0] == 404
    conn = http.client.HTTPConnection("127.0.0.1", guarded.port, timeout=10)  # DNS rebinding: a foreign Host
    conn.request("GET", f"/?token={TOKEN}", headers={"Host": f"evil.example:{guarded.port}"})
    assert conn.getresponse().status == 403
    conn.close()


def test_a_tab_gets_the_public_page_address_for_its_share_links(guarded):
    """server.py hands each tab's Session the address share links must carry: the public
    URL and the token, not the Host the tab happened to use (127.0.0.1 here)."""
    tab = threading.Thread(target=open_tabs, args=(f"ws://127.0.0.1:{guarded.port}/?token={TOKEN}",),
                           kwargs={"holds": [4.0]})
    tab.start()
    try:
        wait_for(lambda: len(guarded.sessions) == 1, what="the tab's session")
        page = next(iter(guarded.sessions.values())).host  # what the Session's share links use
        assert page == f"https://lab.example.org/?token={TOKEN}"
        assert share_link(page, "abc") == (f"https://lab.example.org/?token={TOKEN}"
                                           f"&websocket=wss://lab.example.org/preset/abc?token={TOKEN}")
    finally:
        tab.join()


# ---- in Chromium --------------------------------------------------------------------------------

VIOLATIONS = """window.__csp = []; document.addEventListener('securitypolicyviolation',
  e => window.__csp.push(e.violatedDirective + ' ' + e.blockedURI));"""


@pytest.mark.browser
def test_chromium_loads_the_page_under_the_csp_with_the_token():
    from playwright.sync_api import sync_playwright

    app = App(port=0, token=TOKEN)
    case = dataclasses.replace(paper_scenario("puma560"), surface="inverse", k1=[3.0, 4.0, 5.0])
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            try:
                page = browser.new_page()
                page.add_init_script(VIOLATIONS)
                page.goto(app.url)  # ?token=…: the answer sets the cookie the websocket then brings
                wait_for(lambda: "Connecting" not in page.inner_text("body"), what="the page to connect")
                wait_for(lambda: len(app.sessions) == 1, what="a session")
                session = next(iter(app.sessions.values()))
                assert session.wait_idle(DEADLINE)
                assert page.locator("canvas").count() >= 1
                time.sleep(1.0)
                # the only script-src violation allowed is eval: viser's Gaussian-splat sorter
                # (embind) probes for it at load; tsmc-lab shows no splats
                assert [v for v in page.evaluate("window.__csp") if v != "script-src eval"] == []
                link = share_link(session.host, encode(case))
                assert f"?token={TOKEN}&websocket=ws://127.0.0.1:{app.port}/preset/" in link

                fresh = browser.new_context().new_page()  # no cookie: the link's own tokens
                fresh.add_init_script(VIOLATIONS)
                fresh.goto(link)
                wait_for(lambda: len(app.sessions) == 2, what="the share link's session")
                other = next(s for s in app.sessions.values() if s is not session)
                assert other.wait_idle(DEADLINE) and other.result.scenario == case

                stranger = browser.new_context().new_page()  # no token at all
                response = stranger.goto(f"http://127.0.0.1:{app.port}/")
                assert response.status == 403 and "needs its access token" in stranger.inner_text("body")
                time.sleep(1.0)
                assert len(app.sessions) == 2
            finally:
                browser.close()
    finally:
        app.stop()
