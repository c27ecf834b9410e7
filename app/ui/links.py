"""Links that carry a preset.

viser's page connects its websocket to the page URL's path, or to the URL given in its
``?websocket=`` parameter. A share link therefore reads
``http://HOST/?websocket=ws://HOST/preset/CODE``: the page loads as usual and the websocket
request's path carries the preset code. :func:`request_of` is the one place that reaches into
viser's internals for that request (path and Host header); it returns None if they change, and
``tests/test_presets.py`` fails loudly in that case.
"""
from __future__ import annotations

from typing import Any

PREFIX = "/preset/"


def request_of(server: Any, client: Any) -> tuple[str, str] | None:
    """(path, host) of ``client``'s websocket request, or None if unavailable."""
    try:
        connection = server._websock_server._live_connections[client.client_id]
        request = connection.request
        return request.path, request.headers.get("Host", "")
    except (AttributeError, KeyError, TypeError):
        return None


def code_from_path(path: str) -> str | None:
    """The preset code of a websocket path ``/preset/CODE`` (None for any other path)."""
    path = path.partition("?")[0]
    if path.startswith(PREFIX) and len(path) > len(PREFIX):
        return path[len(PREFIX):]
    return None


def share_link(host: str, code: str) -> str:
    return f"http://{host}/?websocket=ws://{host}{PREFIX}{code}"
