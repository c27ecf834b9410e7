"""A cap on what a tab may upload, applied before viser buffers the file.

The only upload is a preset file (JSON, at most :data:`app.core.scenario.presets.MAX_JSON` bytes). viser
assembles an upload from parts in memory and hands the whole file to the callback, so a check in
the callback comes after a 300 MB upload has been buffered. :func:`limit_uploads` replaces the
tab's upload-start handler with one that refuses a transfer whose declared size is over the cap
(its parts are then dropped as they arrive: viser ignores parts of a transfer it does not know),
and the part handler with one that drops a transfer whose parts exceed the cap (a client lying
about the size). What remains is bounded by the websocket message limit (:data:`app.ui.web.guard.MAX_MESSAGE`,
1 MiB per message; viser's own would be 50 MB). A tab may have at most :data:`MAX_OPEN` uploads open
at once (started, not finished), an open one with no part for :data:`IDLE` s is dropped, and a
start beyond them is refused (issue 35: 8000 started uploads of one 15 KB part each held +97 MB
while the tab was open): what a tab's uploads hold is at most ``MAX_OPEN × max_bytes``. This is the one place that reaches into viser's upload internals; the
test fails loudly if they change.
"""
from __future__ import annotations

import time
from typing import Any, Callable

from viser import _messages

MAX_OPEN = 2  # uploads a tab may have open at once
IDLE = 10.0  # s: an open upload with no part for this long is dropped


def limit_uploads(gui: Any, max_bytes: int, refused: Callable[[str, str], None]) -> None:
    """Cap uploads to ``gui`` (a tab's ``client.gui``) at ``max_bytes`` each and :data:`MAX_OPEN`
    open at once; ``refused(name, why)`` is told of each refused file. A second call on the same
    ``gui`` only replaces ``refused``."""
    if getattr(gui, "_tsmc_upload_refused", None) is not None:  # already capped (tests share one gui)
        gui._tsmc_upload_refused = refused
        return
    gui._tsmc_upload_refused = refused
    ws = gui._websock_interface
    start, part = gui._handle_file_transfer_start, gui._handle_file_transfer_part
    states = gui._current_file_upload_states
    seen: dict[str, float] = {}  # an open upload's last start or part (monotonic s)

    def checked_start(client_id: Any, message: Any) -> None:
        if message.size_bytes > max_bytes:
            gui._tsmc_upload_refused(message.filename, f"{message.size_bytes} bytes, more than the {max_bytes} bytes it may have")
            return
        now = time.monotonic()
        for transfer in list(states):
            if now - seen.setdefault(transfer, now) > IDLE:  # idle: dropped (its later parts too)
                states.pop(transfer, None)
        for transfer in [t for t in seen if t not in states]:  # finished or dropped
            del seen[transfer]
        if len(states) >= MAX_OPEN:
            gui._tsmc_upload_refused(message.filename, f"{len(states)} uploads of this tab are still open (at most "
                                     f"{MAX_OPEN} at once; one with nothing sent for {IDLE:g} s is dropped)")
            return
        seen[message.transfer_uuid] = now
        start(client_id, message)

    def checked_part(client_id: Any, message: Any) -> None:
        state = states.get(message.transfer_uuid)
        if state is not None and state["transferred_bytes"] + len(message.content) > max_bytes:
            states.pop(message.transfer_uuid, None)
            size = state["transferred_bytes"] + len(message.content)
            gui._tsmc_upload_refused(state["filename"], f"{size} bytes, more than the {max_bytes} bytes it may have")
            return
        if state is not None:
            seen[message.transfer_uuid] = time.monotonic()
        part(client_id, message)

    ws.unregister_handler(_messages.FileTransferStartUpload, start)
    ws.unregister_handler(_messages.FileTransferPart, part)
    ws.register_handler(_messages.FileTransferStartUpload, checked_start)
    ws.register_handler(_messages.FileTransferPart, checked_part)
