"""Uploads are capped before viser buffers them (app/ui/web/uploads.py)."""
import json
import uuid

import pytest

from deadlines import DEADLINE
from viser import _messages

from app.core import paper_scenario
from app.core.scenario.presets import MAX_JSON, from_preset_json, to_preset_json
from app.ui.server.app import App
from app.ui.tab.session import Session


@pytest.fixture()
def tab():
    """A tab, its GUI's upload handlers, the preset button's id and the list of what the tab is told."""
    app = App(port=0)
    s = Session(app.server, scheduler=app.scheduler)
    try:
        assert s.wait_idle(DEADLINE)
        refused = []
        s.on_error = lambda title, text: refused.append(text)  # what the tab would be told
        yield s, s.gui._websock_interface._incoming_handlers, s.controls.load_preset._impl.uuid, refused
    finally:
        s.close()
        app.stop()


def test_an_oversized_upload_is_refused_before_buffering_and_a_preset_still_loads(tab):
    s, handlers, button, refused = tab
    gui = s.gui
    start = handlers[_messages.FileTransferStartUpload]
    part = handlers[_messages.FileTransferPart]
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


def test_unfinished_uploads_are_bounded_per_tab(tab, monkeypatch):
    """Issue 35: 8000 started uploads of one 15 KB part each from one tab held +97 MB while the tab
    was open. A tab has at most MAX_OPEN uploads open (at most MAX_OPEN × MAX_JSON bytes held), the
    other starts are refused and said, and an idle one is dropped."""
    import time
    from types import SimpleNamespace

    from app.ui.web import uploads

    s, handlers, button, refused = tab
    gui = s.gui
    def begin(name: str) -> str:
        t = str(uuid.uuid4())
        for h in handlers[_messages.FileTransferStartUpload]:
            h(0, _messages.FileTransferStartUpload(button, t, name, "application/json", 2, 16_000))
        for h in handlers[_messages.FileTransferPart]:
            h(0, _messages.FileTransferPart(button, t, 0, b"x" * 15_000))  # one part of two
        return t

    for _ in range(8000):
        begin("x.json")
    states = gui._current_file_upload_states
    held = sum(len(p) for st in states.values() for p in st["parts"].values() if p is not None)
    assert len(states) == uploads.MAX_OPEN and held <= uploads.MAX_OPEN * MAX_JSON, (len(states), held)
    assert len(refused) == 8000 - uploads.MAX_OPEN and "still open (at most 2 at once" in refused[-1]
    later = time.monotonic() + uploads.IDLE + 1  # the open ones idle: dropped at the next start
    monkeypatch.setattr(uploads, "time", SimpleNamespace(monotonic=lambda: later))
    t = begin("y.json")
    assert list(states) == [t] and len(refused) == 8000 - uploads.MAX_OPEN
