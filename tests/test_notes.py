"""Every "what to try" note shows what it says (notes live in robots/*/robot.json; the 2-link
arm's teaching material is its lessons, tests/test_lessons.py, and one note: what the optimiser
trades away, whose gains tests/test_tune.py re-derives with the tuning)."""
import pytest

from app.core import ROBOT_NAMES
from app.core.studies.notes import holds, measure, notes

CASES = [(robot, i) for robot in ROBOT_NAMES for i in range(len(notes(robot)))]


def test_every_other_arm_has_notes():
    assert all(len(notes(robot)) >= 3 for robot in ROBOT_NAMES if robot != "planar_rr")
    assert [n.text.split("**")[1] for n in notes("planar_rr")] == ["What does the optimiser trade away?"]


@pytest.mark.parametrize("robot, index", CASES)
def test_note_is_backed_by_a_run(robot, index):
    note = notes(robot)[index]
    for check in note.check:
        base, tried = measure(note.base, check["metric"]), measure(note.tried, check["metric"])
        assert holds(note, base, tried, check), (note.text, check)


def test_the_friction_note_says_where_the_arm_stalls():
    """It said "near e = 0" where joint 1 stalls at e = −0.29 rad: the quoted numbers are checked."""
    (note,) = [n for n in notes("puma560") if "Friction" in n.text]
    assert "near e = 0" not in note.text and "0.3 rad" in note.text
    assert {c["metric"] for c in note.check} >= {"t_e", "e_end", "tau_end"}
