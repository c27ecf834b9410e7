"""What the served page gets besides viser's client: one small script, run before the client starts.

It does two things, both before anything is drawn:

* **The window's size travels with the websocket request.** viser's page opens its websocket from
  a web worker, to a URL the page hands that worker in one ``set_server`` message; the script adds
  ``window=WIDTHxHEIGHT`` (CSS pixels, ``innerWidth`` × ``innerHeight``) to that URL's query. The
  server reads it when the tab connects (:func:`window_of`) and decides the tab's layout once,
  from the window it will be drawn in (:mod:`app.ui.tab.layout`), instead of negotiating it from
  the 3D canvas's reports while the columns dock (three rounds of timers did not make that hold
  on a busy machine: issue 31). The 3D canvas's own reports cannot say it: they come in device
  pixels, scaled by the page's adaptive resolution, and change as the columns dock.
* **The teacher's token travels too**: a page opened with ``?teacher=T`` (the teacher's address
  the server prints) adds it to the same URL, so the server knows the tab is the teacher's
  (:func:`teacher_of`; the page's own websocket URL has no query of the page's).
* **viser's Gaussian-splat sorter is not started.** The client starts it at load whether or not a
  scene has splats (ours never has), and its WebAssembly bindings build functions from strings,
  which the page's Content-Security-Policy forbids (no ``'unsafe-eval'``, :mod:`app.ui.web.guard`):
  every load raised an EvalError. The script answers the client's fetch of an inline WebAssembly
  module (the sorter's; the page's other module, zstd, comes from the loader itself) with a
  promise that never settles, so the sorter is never built and nothing asks for eval.

* **The page says when it is hidden** (a background browser tab, a minimized window: the Page
  Visibility API), so that the server stops drawing for it (its replay, its live frames: issue 37).
  The script keeps the worker that was given ``set_server`` (the one that holds viser's websocket)
  and posts it ``{type: "send", message}``, as viser's own client sends a message: a
  ``GuiUpdateMessage`` for the uuid :data:`VISIBILITY`, which no GUI handle has (viser's are
  uuid4s), with the value ``"hidden"`` or ``"visible"``; at every visibility change, and once on
  connecting if the page is hidden then (a tab opened in the background). The server reads it with
  :func:`on_visibility`. Why this way and not a request of its own (``fetch("/visibility?…")``):
  the report travels on the tab's own websocket, in order with its other messages, so it needs no
  id of the tab (viser's client id is not known to the page), no token check of its own, and it
  reaches the very process that serves the tab behind a proxy with several app processes; a
  hidden GUI handle would have done the same, but the page would first have to learn its uuid
  from the messages the server sends.

:func:`patch_page` puts the script at the top of the page's ``<head>`` (the guard calls it on
viser's answer for the page); the page's CSP allows inline scripts for viser's own loader.
"""
from __future__ import annotations

import gzip
import re
import urllib.parse
from typing import Any, Callable

WINDOW_PARAM = "window"
TEACHER_PARAM = "teacher"  # the teacher's token, from the page's address to its websocket (app.ui.jobs.classroom)
SMALLEST, LARGEST = 200, 20000  # CSS px: a window size outside this is not believed (a hostile or broken page)
VISIBILITY = "tsmc-lab-visibility"  # the uuid of the page's visibility reports (no GUI handle's: viser's are uuid4)
PAGE_SCRIPT = f"""
(() => {{
  const post = Worker.prototype.postMessage;
  let socket = null;  // viser's websocket worker: the one given set_server
  const report = () => {{
    if (socket !== null) post.call(socket, {{ type: "send", message: {{ type: "GuiUpdateMessage", uuid: "{VISIBILITY}",
      updates: {{ value: document.hidden ? "hidden" : "visible" }} }} }});
  }};
  Worker.prototype.postMessage = function (message, ...rest) {{
    if (message && message.type === "set_server" && typeof message.server === "string") {{
      try {{
        const url = new URL(message.server);
        url.searchParams.set("{WINDOW_PARAM}", Math.round(innerWidth) + "x" + Math.round(innerHeight));
        const teacher = new URLSearchParams(location.search).get("{TEACHER_PARAM}");
        if (teacher) url.searchParams.set("{TEACHER_PARAM}", teacher);
        message = {{ ...message, server: url.href }};
      }} catch (e) {{}}
      if (socket !== this) {{
        socket = this;
        this.addEventListener("message", (e) => {{ if (e.data && e.data.type === "connected" && document.hidden) report(); }});
      }}
    }}
    return post.call(this, message, ...rest);
  }};
  document.addEventListener("visibilitychange", report);
  const get = window.fetch;
  window.fetch = function (input, ...rest) {{
    if (typeof input === "string" && input.startsWith("data:application/wasm")) return new Promise(() => {{}});
    return get.call(this, input, ...rest);
  }};
}})();
"""
MARKER = b"<!-- tsmc-lab page script -->"
_HEAD = re.compile(rb"<head[^>]*>", re.IGNORECASE)
_cache: dict[tuple[int, int, bool], bytes] = {}  # (id, length, gzipped) of viser's page -> ours


def inject(html: bytes) -> bytes:
    """``html`` with :data:`PAGE_SCRIPT` first in its ``<head>`` (unchanged if it has it already, or
    has no head)."""
    if MARKER in html:
        return html
    m = _HEAD.search(html)
    if m is None:
        return html
    tag = MARKER + b"<script>" + PAGE_SCRIPT.encode() + b"</script>"
    return html[:m.end()] + tag + html[m.end():]


def patch_page(response: object) -> None:
    """Put :data:`PAGE_SCRIPT` into viser's answer for the page (``response``: a websockets
    ``Response`` whose body is the HTML, gzipped or not), in place; any other answer is left as
    it is. The patched page is kept per page body, so a page load costs no second compression."""
    headers = getattr(response, "headers", None)
    body = getattr(response, "body", None)
    if getattr(response, "status_code", None) != 200 or headers is None or not isinstance(body, bytes):
        return
    if not headers.get("Content-Type", "").startswith("text/html"):
        return
    zipped = headers.get("Content-Encoding", "identity") == "gzip"
    key = (id(body), len(body), zipped)
    patched = _cache.get(key)
    if patched is None:
        html = inject(gzip.decompress(body) if zipped else body)
        patched = gzip.compress(html, mtime=0) if zipped else html
        _cache.clear()  # one page: viser's body object is cached and stays the same
        _cache[key] = patched
    response.body = patched  # type: ignore[attr-defined]
    del headers["Content-Length"]
    headers["Content-Length"] = str(len(patched))


def window_of(path: str) -> tuple[int, int] | None:
    """The window size (CSS px) a page sent with its websocket request ``path``
    (``…?window=1280x720``), or None if there is none or it is not a believable size."""
    values = urllib.parse.parse_qs(urllib.parse.urlsplit(path).query).get(WINDOW_PARAM, [])
    if len(values) != 1:
        return None
    m = re.fullmatch(r"(\d{1,5})x(\d{1,5})", values[0])
    if m is None:
        return None
    w, h = int(m[1]), int(m[2])
    return (w, h) if SMALLEST <= w <= LARGEST and SMALLEST <= h <= LARGEST else None


def hidden_of(message: Any) -> bool | None:
    """True (hidden) or False (shown) if ``message`` is a page's visibility report (see the module
    docstring), None for any other message."""
    if getattr(message, "uuid", None) != VISIBILITY or not isinstance(getattr(message, "updates", None), dict):
        return None
    return {"hidden": True, "visible": False}.get(message.updates.get("value"))


def visibility_message(hidden: bool) -> dict[str, Any]:
    """The report the page script sends (as viser's client does: msgpack of this dict), for clients
    without a page (tests, benches)."""
    return {"type": "GuiUpdateMessage", "uuid": VISIBILITY, "updates": {"value": "hidden" if hidden else "visible"}}


def on_visibility(server: Any, callback: Callable[[int, bool], None]) -> None:
    """Call ``callback(client_id, hidden)`` for every visibility report of any tab of viser
    ``server`` (on viser's event loop, in the order of each tab's messages: keep it short).

    A handler on the server's websocket interface sees every client's messages, also those that
    come before the tab's session is built (viser runs its connect callbacks on a thread pool);
    viser's own GUI handlers find no handle with this uuid and leave the message alone."""
    from viser._messages import GuiUpdateMessage

    def handle(client_id: int, message: Any) -> None:
        hidden = hidden_of(message)
        if hidden is not None:
            callback(client_id, hidden)

    server._websock_server.register_handler(GuiUpdateMessage, handle)


def teacher_of(path: str) -> str | None:
    """The teacher token a page sent with its websocket request ``path`` (``…?teacher=T``), or None."""
    values = urllib.parse.parse_qs(urllib.parse.urlsplit(path).query).get(TEACHER_PARAM, [])
    return values[0] if len(values) == 1 and len(values[0]) <= 256 else None
