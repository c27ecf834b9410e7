"""Every teaching note shows what it says (notes live in robots/*/robot.json)."""
import pytest

from app.core import ROBOT_NAMES, simulate
from app.core.notes import holds, notes

CASES = [(robot, i) for robot in ROBOT_NAMES for i in range(len(notes(robot)))]


def test_every_preset_has_notes():
    assert all(len(notes(robot)) >= 3 for robot in ROBOT_NAMES)


@pytest.mark.parametrize("robot, index", CASES)
def test_note_is_backed_by_a_run(robot, index):
    note = notes(robot)[index]
    base, tried = simulate(note.base), simulate(note.tried)
    assert base.status == tried.status == "ok"
    assert holds(note, base.metrics, tried.metrics), note.text
