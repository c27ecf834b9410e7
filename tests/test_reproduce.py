"""app/reproduce.py: the tables of docs/science.md ("Reproduced tables"), with a line of progress per case."""
from app.reproduce import markdown, run_all


def test_reproduce_says_each_case_as_it_is_done_and_tabulates_every_joint():
    lines = []
    rows = run_all(lines.append, robots=("planar_rr",))
    assert [line.split(":")[0] for line in lines] == [f"case {k}/4" for k in range(1, 5)]
    assert all("s so far" in line and "s left" in line for line in lines)
    assert lines[-1].endswith("about 0 s left)")
    assert len(rows) == 4 * 2  # four cases, two joints
    text = markdown(rows)
    assert "Table I" in text and "Table II" not in text
    assert "accurate integrator: " in text and "rtol" in text
