"""A cap on what a tab may upload, applied before viser buffers the file.

The only upload is a preset file (JSON, at most :data:`app.core.scenario.presets.MAX_JSON` bytes). viser
assembles an upload from parts in memory and hands the whole file to the callback, so a check in
the callback comes after a 300 MB upload has been buffered. :func:`limit_uploads` replaces the
tab's upload-start handler with one that refuses a transfer whose declared size is over the cap
(its parts are then dropped as they arrive: viser ignores parts of a transfer it does not know),
and the part handler with one that drops a transfer whose parts exceed the cap (a client lying
about the size). What remains is bounded by the websocket message limit (:data:`app.ui.guard.MAX_MESSAGE`,
1 MiB per message; viser's own would be 50 MB). This is the one place that reaches into viser's upload internals; the
test fails loudly if they change.
"""
from __future__ import annotations

from typing import Any, Callable

from viser import _messages


def limit_uploads(gui: Any, max_bytes: int, refused: Callable[[str, int], None]) -> None:
    """Cap uploads to ``gui`` (a tab's ``client.gui``) at ``max_bytes``; ``refused(name, size)``
    is told of each refused file. A second call on the same ``gui`` only replaces ``refused``."""
    if getattr(gui, "_tsmc_upload_refused", None) is not None:  # already capped (tests share one gui)
        gui._tsmc_upload_refused = refused
        return
    gui._tsmc_upload_refused = refused
    ws = gui._websock_interface
    start, part = gui._handle_file_transfer_start, gui._handle_file_transfer_part
    states = gui._current_file_upload_states

    def checked_start(client_id: Any, message: Any) -> None:
        if message.size_bytes > max_bytes:
            gui._tsmc_upload_refused(message.filename, message.size_bytes)
            return
        start(client_id, message)

    def checked_part(client_id: Any, message: Any) -> None:
        state = states.get(message.transfer_uuid)
        if state is not None and state["transferred_bytes"] + len(message.content) > max_bytes:
            states.pop(message.transfer_uuid, None)
            gui._tsmc_upload_refused(state["filename"], state["transferred_bytes"] + len(message.content))
            return
        part(client_id, message)

    ws.unregister_handler(_messages.FileTransferStartUpload, start)
    ws.unregister_handler(_messages.FileTransferPart, part)
    ws.register_handler(_messages.FileTransferStartUpload, checked_start)
    ws.register_handler(_messages.FileTransferPart, checked_part)
