"""Every "what to try" note shows what it says (notes live in robots/*/robot.json; the 2-link
arm's teaching material is its lessons, tests/test_lessons.py)."""
import pytest

from app.core import ROBOT_NAMES
from app.core.studies.notes import holds, measure, notes

CASES = [(robot, i) for robot in ROBOT_NAMES for i in range(len(notes(robot)))]


def test_every_other_arm_has_notes():
    assert all(len(notes(robot)) >= 3 for robot in ROBOT_NAMES if robot != "planar_rr")
    assert notes("planar_rr") == []


@pytest.mark.parametrize("robot, index", CASES)
def test_note_is_backed_by_a_run(robot, index):
    note = notes(robot)[index]
    key = note.check["metric"]
    base, tried = measure(note.base, key), measure(note.tried, key)
    assert holds(note, base, tried), note.text
