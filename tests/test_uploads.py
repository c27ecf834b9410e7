"""Uploads are capped before viser buffers them (app/ui/uploads.py)."""
import json
import uuid

from deadlines import DEADLINE
from viser import _messages

from app.core import paper_scenario
from app.core.scenario.presets import MAX_JSON, from_preset_json, to_preset_json
from app.ui.server import App
from app.ui.session import Session


def test_an_oversized_upload_is_refused_before_buffering_and_a_preset_still_loads():
    app = App(port=0)
    s = Session(app.server, scheduler=app.scheduler)
    try:
        assert s.wait_idle(DEADLINE)
        gui = s.gui
        handlers = gui._websock_interface._incoming_handlers
        start = handlers[_messages.FileTransferStartUpload]
        part = handlers[_messages.FileTransferPart]
        button = s.controls.load_preset._impl.uuid
        refused = []
        s.on_error = lambda title, text: refused.append(text)  # what the tab would be told
        big = str(uuid.uuid4())
        for h in start:
            h(0, _messages.FileTransferStartUpload(button, big, "huge.json", "application/json", 3000, 300_000_000))
        assert big not in gui._current_file_upload_states and refused and "300000000 bytes" in refused[0]
        for h in part:  # its parts are dropped, not buffered
            h(0, _messages.FileTransferPart(button, big, 0, b"x" * 100_000))
        assert big not in gui._current_file_upload_states
        liar = str(uuid.uuid4())  # declares a small file, then sends more than the cap
        for h in start:
            h(0, _messages.FileTransferStartUpload(button, liar, "liar.json", "application/json", 2, 100))
        for h in part:
            h(0, _messages.FileTransferPart(button, liar, 0, b"x" * (MAX_JSON + 1)))
        assert liar not in gui._current_file_upload_states and len(refused) == 2
        case = paper_scenario("puma560")
        content = to_preset_json(case).encode()
        ok = str(uuid.uuid4())
        for h in start:
            h(0, _messages.FileTransferStartUpload(button, ok, "case.json", "application/json", 1, len(content)))
        for h in part:
            h(0, _messages.FileTransferPart(button, ok, 0, content))
        assert ok not in gui._current_file_upload_states  # assembled (no browser here to call back)
        assert s.controls.load_preset.value.content == content
        s._load(from_preset_json, s.controls.load_preset.value.content)  # what the button's callback does
        assert s.wait_idle(DEADLINE) and s.result.scenario == case and json.loads(content)["tsmc_lab_preset"] == 1
    finally:
        s.close()
        app.stop()
