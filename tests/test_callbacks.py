"""The one guard of a tab's callbacks and of what its page sends (app/ui/views/callbacks.py, issue 35):
raw websocket messages, as a hostile page would send them, to a running server's tabs."""
import html
import logging
import pathlib
import re

import pytest
from deadlines import DEADLINE, wait
from serving import RawTab
from viser._messages import GuiUpdateMessage

from app.ui.server.app import App
from app.ui.views.callbacks import guarded, short_numbers

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def app():
    a = App(port=0)
    yield a
    a.stop()


@pytest.fixture()
def tab(app):
    """(raw client, its Session), the first run shown."""
    before = set(app.sessions)
    raw = RawTab(f"ws://127.0.0.1:{app.port}/")
    try:
        assert wait(lambda: set(app.sessions) - before)
        (key,) = set(app.sessions) - before
        s = app.sessions[key]
        assert s.wait_idle(DEADLINE)
        yield raw, s
    finally:
        raw.close()


def said(s) -> str:
    """Everything the tab says in words: the status line, its alerts, the long-job tabs' statuses."""
    return html.unescape(" | ".join([s.results.status.content, s.results.alerts.content, s.longjobs.gainmap.status.content,
                                     s.longjobs.robust.status.content, s.longjobs.tuner.status.content]))


def refusals(caplog) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.name == "tsmc-lab" and "not run" in r.getMessage()]


def test_every_callback_the_ui_registers_runs_through_the_guard(app):
    """One mechanism, in one place: the UI registers no callback but through views/callbacks.py's
    on(), and every callback of a tab's controls is a guarded one."""
    direct = re.compile(r"\.on_(update|click|upload)\(")
    offenders = [f"{path.relative_to(ROOT)}:{n}" for path in sorted((ROOT / "app" / "ui").rglob("*.py"))
                 if path.name != "callbacks.py"
                 for n, line in enumerate(path.read_text().splitlines(), 1) if direct.search(line)]
    assert not offenders, offenders
    raw = RawTab(f"ws://127.0.0.1:{app.port}/")
    try:
        assert wait(lambda: any(s.gui is not app.server.gui for s in app.sessions.values()))
        s = next(iter(app.sessions.values()))
        callbacks = [cb for h in s.gui._gui_input_handle_from_uuid.values() for cb in h._impl.update_cb]
        assert len(callbacks) > 60 and all(guarded(cb) for cb in callbacks)
    finally:
        raw.close()


def _control(path: str):
    """The control at ``path`` of a Session ("controls.beta.0" → s.controls.beta[0])."""
    def get(s):
        obj = s
        for part in path.split("."):
            obj = obj[int(part)] if part.isdigit() else getattr(obj, part)
        return obj
    return get


# (control, value sent, what the tab says) — issue 35's list: letters or None in a slider, unknown
# dropdown values, int() of NaN or inf, "99" as the kick joint, a 309-digit budget; and a slider's
# range widened by the page
REFUSED = [
    ("controls.beta.0", "abc", "not run: β1: 'abc' is not a number"),
    ("controls.k2.1", None, "not run: k2 joint 2: None is not a number"),
    ("controls.robot", "no such arm", "Not run</b>: Robot: 'no such arm' is not one of its options"),
    ("controls.controller", "PID", "not run: Controller: 'PID' is not one of its options"),
    ("controls.plant", "the moon", "not run: Plant: 'the moon' is not one of its options"),
    ("controls.surface", "sideways", "not run: β read as: 'sideways' is not one of its options"),
    ("longjobs.gainmap.x_field", "zeta", "not run: X gain: 'zeta' is not one of its options"),
    ("longjobs.gainmap.size", float("nan"), "not run: Cells per axis: nan is not a number"),
    ("longjobs.tuner.budget", float("inf"), "not run: Evaluations: inf is not a number"),
    ("longjobs.tuner.budget", 1e308, "not run: Evaluations: at most 2000 (got 1e+308)"),
    ("longjobs.tuner.seeds", float("nan"), "not run: Noise seeds: nan is not a number"),
    ("longjobs.robust.count", float("-inf"), "not run: Cases: -inf is not a number"),
    ("live.controls.kick_time", float("nan"), "Not run</b>: Kick duration (s): nan is not a number"),
    ("live.controls.kick", "99", "Not run</b>: Kick joint: '99' is not one of its options"),
    ("live.controls.speed", 50.0, "Not run</b>: Speed (× real time): at most 1 (got 50)"),
    ("longjobs.tuner.seed", -1, "not run: Tuning seed: at least 0 (got -1)"),  # seeds checked before queueing
    ("longjobs.robust.seed", 1e308, "not run: Study seed: at most 2147483647 (got 1e+308)"),
    ("controls.linked", "yes", "Not run</b>: Same gains on every joint: 'yes' is not a tick (true or false)"),
    ("controls.code", "x" * 20_000, "Not run</b>: Preset code: 20000 characters, more than 16384"),
]


@pytest.mark.parametrize("path, value, text", REFUSED, ids=[f"{p}={str(v)[:8]}" for p, v, _ in REFUSED])
def test_a_value_no_page_sends_is_refused_said_and_logged_once(tab, caplog, path, value, text):
    raw, s = tab
    handle = _control(path)(s)
    before = handle.value
    caplog.set_level(logging.WARNING, "tsmc-lab")
    raw.send(GuiUpdateMessage(handle._impl.uuid, {"value": value}))
    assert wait(lambda: text in said(s)), said(s)
    assert handle.value == before  # what is in force
    assert len(refusals(caplog)) == 1, refusals(caplog)
    assert s.wait_idle(DEADLINE) and s.result.scenario == s.runs.wanted


def test_a_slider_range_the_page_sends_is_not_taken(tab):
    """The page sends a control's value only: a client that sent β1's max along with a value
    beyond it ran β1 = 999 (the panel checks against the slider's range)."""
    raw, s = tab
    beta = s.controls.beta[0]
    raw.send(GuiUpdateMessage(beta._impl.uuid, {"max": 1000.0, "value": 999.0}))
    assert wait(lambda: "not run: β1 is at most 50 (got 999)" in s.results.status.content), s.results.status.content
    assert beta.max == 50.0 and beta.value == 15.0 and s.runs.wanted.beta[0] == 15.0


def test_a_callback_that_raises_is_said_logged_once_and_its_control_put_back(tab, caplog, monkeypatch):
    raw, s = tab
    caplog.set_level(logging.WARNING, "tsmc-lab")

    def broken():
        raise RuntimeError("the replay broke")

    monkeypatch.setattr(s.playback, "_scrub", broken)
    time = s.playback.time
    before = time.value
    raw.send(GuiUpdateMessage(time._impl.uuid, {"value": 0.5}))
    assert wait(lambda: "Not run</b>: Time (s): RuntimeError: the replay broke" in s.results.alerts.content)
    assert wait(lambda: time.value == before)  # put back to what its callbacks took
    assert len(refusals(caplog)) == 1


def test_an_error_in_the_edit_path_is_said_and_the_panel_put_back(tab, caplog, monkeypatch):
    """The coalesced read of the panel (a later thread) runs through the same guard: a KeyError
    there printed a traceback and said nothing."""
    raw, s = tab
    caplog.set_level(logging.WARNING, "tsmc-lab")

    def broken():
        raise KeyError("no such field")

    monkeypatch.setattr(s.controls, "read", broken)
    k1 = s.controls.k1[0]
    raw.send(GuiUpdateMessage(k1._impl.uuid, {"value": 20.0}))
    assert wait(lambda: "not run: k1 joint 1: KeyError: 'no such field' — k1 joint 1 back to 5" in s.results.status.content)
    assert k1.value == 5.0 and len(refusals(caplog)) == 1


def test_numbers_are_shown_short():
    assert short_numbers(f"got {10**308}") == "got 1.00e+308"
    assert short_numbers("0.30000000000000004 and 12345") == "0.30000000000000004 and 12345"
    assert short_numbers(str(-(10**400))) == "-1.00e+400"
