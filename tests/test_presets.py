"""Presets: JSON files and link codes carry the full scenario; bad ones are refused clearly."""
import base64
import dataclasses
import json
import zlib

import pytest
from deadlines import DEADLINE

from app.core import paper_scenario
from app.core.scenario.presets import decode, encode, from_preset_json, to_preset_json
from app.core.studies.notes import holds, notes
from app.ui.web.links import code_from_path, share_link
from app.ui.server.app import App
from app.ui.tab.session import Session

CASE = dataclasses.replace(paper_scenario("puma560"), surface="inverse", control=200.0, k1=[3, 4, 5], seed=9)


def test_json_and_code_round_trip():
    assert from_preset_json(to_preset_json(CASE, note="for lab 2")) == CASE
    code = encode(CASE)
    assert decode(code) == CASE
    assert all(c.isalnum() or c in "-_" for c in code) and len(code) < 600


@pytest.mark.parametrize(
    "code, message",
    [
        ("", "preset code: must be 1 to"),
        ("!!!", "preset code: not a tsmc-lab preset code"),
        (base64.urlsafe_b64encode(zlib.compress(b"[1, 2]")).decode().rstrip("="), "preset: expected"),
        (base64.urlsafe_b64encode(zlib.compress(b" " * 100_000)).decode().rstrip("="), "expands beyond"),
    ],
)
def test_bad_codes(code, message):
    with pytest.raises(ValueError, match=message):
        decode(code)


def test_bad_preset_field_is_named():
    doc = json.loads(to_preset_json(CASE))
    doc["scenario"]["gamma"] = 3.0
    with pytest.raises(ValueError, match=r"gamma: must be in the open interval \(1, 2\)"):
        from_preset_json(json.dumps(doc))


def test_link_paths():
    link = share_link("example.org:8080", "abc")
    assert link == "http://example.org:8080/?websocket=ws://example.org:8080/preset/abc"
    assert code_from_path("/preset/abc") == "abc" and code_from_path("/") is None


def test_a_session_opened_with_a_code_runs_that_case():
    app = App(port=0)
    try:
        s = Session(app.server, scheduler=app.scheduler, preset_code=encode(CASE))
        assert s.wait_idle(DEADLINE) and s.result.scenario == CASE
        assert s.controls.control.value == "200 Hz" and s.controls.surface.value.startswith("1/β")
        assert "Opened from a link" in s.controls.case_line.content
        s._share()
        assert decode(s.controls.code.value) == CASE and "/preset/" in s.controls.share_text.content
        s._load(decode, "garbage")
        assert "preset not loaded" in s.results.status.content
        s._load(from_preset_json, to_preset_json(paper_scenario("planar_rr")).encode())
        assert s.wait_idle(DEADLINE) and s.result.scenario == paper_scenario("planar_rr")
        s.close()
    finally:
        app.stop()


def test_note_buttons_apply_the_note(tmp_path):
    """The PUMA's "what to try" notes; the 2-link arm's one note (the optimiser's; it has lessons)."""
    app = App(port=0)
    s = None
    try:
        s = Session(app.server, scheduler=app.scheduler)
        assert s.wait_idle(DEADLINE) and s.controls.notes_folder.visible and "optimiser" in s.controls.notes.content
        assert s.controls.note_buttons[0].visible and not s.controls.note_buttons[1].visible
        s.controls.robot.value = "PUMA 560 (§4.2)"
        assert s.wait_idle(DEADLINE)
        assert s.controls.notes_folder.visible and s.controls.note_buttons[0].visible and "inverse" in s.controls.notes.content
        s.controls.note_buttons[0].value = True  # a click
        assert s.wait_idle(DEADLINE) and s.result.scenario == notes("puma560")[0].tried
    finally:
        if s is not None:  # a failed assert must not leave the tab's threads to the next test
            s.close()
        app.stop()


def test_holds_can_fail():
    note = notes("puma560")[1]  # TV ratio ≥ 100
    assert not holds(note, [{"tv": 100.0}] * 3, [{"tv": 2000.0}] * 3)
    assert holds(note, [{"tv": 100.0}] * 3, [{"tv": 20000.0}] * 3)


def test_hostile_presets_are_refused_with_a_message():
    """Issue "hardening" 4: a seed beyond 2**63 (it killed the tab's connection: msgpack), and a
    deeply nested JSON (RecursionError, which only ValueError handlers did not catch)."""
    doc = json.loads(to_preset_json(CASE))
    doc["scenario"]["seed"] = 2**64
    with pytest.raises(ValueError, match=r"seed: must be an integer in \[0, 2\*\*63\)"):
        from_preset_json(json.dumps(doc))
    with pytest.raises(ValueError, match="nested too deeply"):
        from_preset_json("[" * 3000 + "]" * 3000)
    doc = json.loads(to_preset_json(CASE))
    doc["scenario"]["noise_sample_time"] = 1e-7  # 10^8 noise samples: refused, not allocated
    with pytest.raises(ValueError, match="noise_sample_time: must be a whole multiple of dt"):
        from_preset_json(json.dumps(doc))
    doc = json.loads(to_preset_json(paper_scenario("panda")))
    doc["scenario"]["duration"] = 600.0  # 600 s on 7 joints at 1 ms: 4.2e6 joint-steps
    with pytest.raises(ValueError, match=r"exceeds the budget of 1e\+06 \(at dt = 0.001 s this robot allows at most 142.857 s\)"):
        from_preset_json(json.dumps(doc))


NUMBERS = ("beta", "gamma", "k1", "k2", "rho", "boundary", "lam", "kp", "kd", "uncertainty", "uncertainty_mix",
           "noise_power", "noise_sample_time", "seed", "duration", "dt", "control", "q_noise", "velocity_cutoff",
           "q0", "v0", "band")


@pytest.mark.parametrize("name", NUMBERS)
def test_a_400_digit_integer_is_refused_naming_its_field(name):
    """Issue 25 item 3: a 400-digit integer (float() raises OverflowError, which handlers of
    ValueError did not catch: the tab hung on its first run) in a file, a code or a link."""
    doc = json.loads(to_preset_json(CASE))
    doc["scenario"][name] = 10**400 if name not in ("uncertainty_mix", "q0", "v0") else [10**400] * 3
    text = json.dumps(doc)
    for load, given in ((from_preset_json, text),
                        (decode, base64.urlsafe_b64encode(zlib.compress(text.encode())).decode().rstrip("="))):
        with pytest.raises(ValueError, match=rf"^{name}(\[0\])?: must be .*an integer of 401 digits") as caught:
            load(given)
        assert len(str(caught.value)) < 200  # said, not printed in full


def test_a_link_with_a_huge_integer_opens_the_opening_case_and_says_why(monkeypatch):
    doc = json.loads(to_preset_json(CASE))
    doc["scenario"]["k1"] = 10**400
    code = base64.urlsafe_b64encode(zlib.compress(json.dumps(doc).encode())).decode().rstrip("=")
    said = []
    monkeypatch.setattr(Session, "on_error", lambda self, title, text: said.append((title, text)))
    app = App(port=0)
    try:
        s = Session(app.server, scheduler=app.scheduler, preset_code=code)
        assert s.wait_idle(DEADLINE) and s.result.scenario.robot == "planar_rr"
        assert said and said[0][0] == "Preset link not loaded" and said[0][1].startswith("k1[0]: must be")
        s.close()
    finally:
        app.stop()
