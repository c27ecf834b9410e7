"""The class (issue 34): the teacher's tab pushes a case and runs a challenge; students answer from
their tabs; the server checks each answer with the accurate integrator and ranks them. Tabs here
are Sessions on one App (browserless) and raw websocket clients of a running App."""
import asyncio
import csv
import html
import dataclasses
import io
import time

import pytest
from deadlines import DEADLINE, wait

from app.core import Challenge, entry_case, opening_scenario, score, simulate_accurate
from app.ui.jobs.classroom import MAX_ANSWERS, NotTeacher
from app.ui.server.app import App
from app.ui.tab.classroom import GOAL_WORDS
from app.ui.tab.session import Session

BASE = dataclasses.replace(opening_scenario("planar_rr"), duration=2.0)  # u = 1 with noise, 2 s


@pytest.fixture()
def classroom():
    """An App, the teacher's tab and three student tabs on it."""
    app = App(port=0, teacher_token="teacher-secret-1")
    make = lambda teacher: Session(app.server, scheduler=app.scheduler, classroom=app.classroom, teacher=teacher)  # noqa: E731
    teacher = make(True)
    students = [make(False) for _ in range(3)]
    assert all(s.wait_idle(DEADLINE) for s in [teacher, *students])
    yield app, teacher, students
    for s in [teacher, *students]:
        s.close()
    app.stop()


def test_a_pushed_case_reaches_every_student_who_may_follow_or_keep_theirs(classroom):
    app, teacher, students = classroom
    case = dataclasses.replace(BASE, beta=9.0, k2=44.0)
    teacher.apply(case)
    assert teacher.wait_idle(DEADLINE)
    assert wait(lambda: "3</b> student tabs connected" in teacher.classroom.line.content)
    sent = time.monotonic()
    teacher.classroom._push()
    assert wait(lambda: all(s.classroom.banner.visible and s.classroom.follow.visible for s in students))
    print(f"pushed case on 3 student tabs after {time.monotonic() - sent:.3f} s")
    assert all("The teacher sent a case" in s.classroom.banner.content for s in students)
    assert all(s.runs.wanted != case for s in students)  # nothing changes until a student says so
    students[0].classroom._follow(True)
    assert students[0].wait_idle(DEADLINE) and students[0].result.scenario == case
    assert "Sent by the teacher" in students[0].controls.case_line.content
    students[1].classroom._follow(False)  # keeps theirs
    assert students[1].result.scenario == opening_scenario("planar_rr") and not students[1].classroom.banner.visible
    with pytest.raises(NotTeacher):  # the class refuses a student's push, whatever calls it
        app.classroom.push(students[2], case)
    with pytest.raises(NotTeacher):
        app.classroom.open(students[2], Challenge(BASE), 5.0)
    assert not hasattr(students[2].classroom, "push")  # and a student's tab has no such control


def test_a_challenge_ranks_the_accurate_results_and_refuses_a_broken_limit(classroom):
    app, teacher, students = classroom
    teacher.apply(BASE)
    assert teacher.wait_idle(DEADLINE)
    panel = teacher.classroom
    panel.goal.value = next(words for words, key in GOAL_WORDS.items() if key == "t_e")
    panel.target.value, panel.peak.value, panel.minutes.value = 0.31, 100.0, 10.0
    panel._open()
    assert wait(lambda: all(s.classroom.folder.visible for s in students))
    words = html.unescape(students[0].classroom.words.content)
    assert "t_e < 0.31 s" in words and "100 N·m" in words and "u = 1, with noise" in words
    answers = {"ada": dict(k1=10.0), "bo": {}, "cy": dict(beta=25.0)}  # t_e 0.309, 0.316, 0.437 s (accurate)
    for s, (name, gains) in zip(students, answers.items()):
        s.apply(dataclasses.replace(BASE, **gains))
        assert s.wait_idle(DEADLINE)
        s.classroom.name.value = name
        s.classroom._submit()
    assert wait(lambda: len(app.classroom.board()) == 3, DEADLINE)
    board = app.classroom.board()
    expected = sorted(answers, key=lambda n: score(app.classroom.current.challenge, simulate_accurate(
        entry_case(app.classroom.current.challenge, dataclasses.replace(BASE, **answers[n])))).value)
    assert [a.name for a in board] == expected == ["ada", "bo", "cy"]
    assert board[0].score.reached and not board[1].score.reached  # 0.309 < 0.31 < 0.316
    assert all(a.case.uncertainty == 1.0 and a.case.duration == 2.0 for a in board)  # the challenge's situation
    assert "ada" in panel.board.content and "cy" in panel.board.content  # the teacher sees the board live
    # a student sees their own answers only, while the challenge is open
    assert wait(lambda: "your rank now: 2 of 3" in students[1].classroom.answers.content)
    assert "checked: t_e = 0.316" in students[1].classroom.answers.content
    assert "ada" not in students[1].classroom.answers.content and "cy" not in students[1].classroom.answers.content
    # an answer that breaks the limit is checked and refused, not ranked
    students[2].apply(dataclasses.replace(BASE, k2=120.0))
    assert students[2].wait_idle(DEADLINE)
    students[2].classroom._submit()
    assert wait(lambda: "not ranked" in students[2].classroom.answers.content, DEADLINE)
    assert "above the limit 100 N·m" in students[2].classroom.answers.content
    assert [a.name for a in app.classroom.board()] == ["ada", "bo", "cy"]
    # a name belongs to its tab; answers per tab are bounded
    students[0].classroom.name.value = "bo"
    students[0].classroom._submit()
    assert "taken by another tab" in students[0].results.alerts.content
    students[0].classroom.name.value = "ada"
    for _ in range(MAX_ANSWERS - 1):
        assert wait(lambda: students[0] not in app.classroom.current.checking, DEADLINE)
        students[0].classroom._submit()
    assert wait(lambda: students[0] not in app.classroom.current.checking, DEADLINE)
    students[0].classroom._submit()
    assert f"{MAX_ANSWERS} answers is the most" in students[0].results.alerts.content
    # the teacher ends it: every tab sees the board, with the gains
    teacher.classroom.stop.value = True  # (a click)
    assert wait(lambda: "ada" in students[1].classroom.answers.content and "ended" in students[1].classroom.words.content)
    rows = list(csv.reader(io.StringIO(app.classroom.csv())))
    assert rows[0][:4] == ["rank", "name", "t_e", "peak_N_m"] and [r[1] for r in rows[1:]] == ["ada", "bo", "cy"]
    assert rows[1][rows[0].index("k1_1")] == rows[1][rows[0].index("k1_2")] == "10"  # a column per joint
    assert "k1" not in rows[0] and all(len(r) == len(rows[0]) for r in rows)


def test_a_display_name_cannot_become_a_spreadsheet_formula_or_markup(classroom):
    app, teacher, students = classroom
    teacher.apply(BASE)
    assert teacher.wait_idle(DEADLINE)
    teacher.classroom._open()
    assert wait(lambda: students[0].classroom.folder.visible)
    students[0].classroom.name.value = "=A1 <img src=x>"
    students[0].classroom._submit()
    assert wait(lambda: len(app.classroom.board()) == 1, DEADLINE)
    assert list(csv.reader(io.StringIO(app.classroom.csv())))[1][1].startswith("'=")
    assert wait(lambda: "&lt;img src=x&gt;" in teacher.classroom.board.content) and "<img" not in teacher.classroom.board.content
    students[1].classroom.name.value = "   "
    students[1].classroom._submit()
    assert "type a display name first" in students[1].results.alerts.content


def test_only_the_teacher_token_makes_a_teachers_tab_also_from_a_raw_websocket_client():
    """A raw client with a wrong teacher token gets a student's tab, told so; with the token, the
    teacher's; a student's client that sends the teacher's push button a click pushes nothing
    (its messages reach only its own tab's controls)."""
    import msgspec.msgpack
    from viser._messages import GuiUpdateMessage
    from websockets.asyncio.client import connect

    from serving import camera_message, drain, subprotocol

    app = App(port=0, teacher_token="teacher-secret-1")
    try:
        async def tabs() -> None:
            base = f"ws://127.0.0.1:{app.port}/"
            async with connect(base + "?teacher=teacher-secret-1", subprotocols=[subprotocol()], max_size=None) as t, \
                       connect(base + "?teacher=guessed-wrong", subprotocols=[subprotocol()], max_size=None) as s:
                for ws in (t, s):
                    await ws.send(camera_message())
                readers = [asyncio.create_task(drain(ws)) for ws in (t, s)]
                async def until(condition) -> bool:  # (wait() would stop this loop, and the clients' reading)
                    end = time.monotonic() + DEADLINE
                    while not condition() and time.monotonic() < end:
                        await asyncio.sleep(0.05)
                    return condition()

                assert await until(lambda: len(app.sessions) == 2 and all(hasattr(x, "classroom") for x in list(app.sessions.values())))
                roles = {x.classroom.teacher: x for x in list(app.sessions.values())}
                assert set(roles) == {True, False}
                student = roles[False]
                assert await until(lambda: "Not the teacher's tab" in html.unescape(student.classroom.banner.content) and student.classroom.banner.visible)
                click = GuiUpdateMessage(roles[True].classroom.push._impl.uuid, {"value": True})
                await s.send(msgspec.msgpack.encode(click.as_serializable_dict()))
                await asyncio.sleep(1.0)
                assert app.classroom.pushed == 0 and "sent a case" not in student.classroom.banner.content
                for r in readers:
                    r.cancel()

        asyncio.run(tabs())
    finally:
        app.stop()


def test_a_verdict_that_comes_before_the_submit_returns_is_not_followed_by_checking(classroom, monkeypatch):
    """A reviewer's race: the tab said "checking…" after the submit returned, so a check done
    by then (an idle cluster) left "checking…" under its own verdict for good."""
    from app.ui.tab.classroom import CHECKING

    app, teacher, students = classroom
    teacher.apply(BASE)
    assert teacher.wait_idle(DEADLINE)
    teacher.classroom._open()
    tab = students[0].classroom
    assert wait(lambda: tab.folder.visible)

    def at_once(session, name, sc, said):  # the verdict is told before submit returns
        said("checked: t_e = 0.1, peak 50 N·m")
        return name

    monkeypatch.setattr(app.classroom, "submit", at_once)
    tab.name.value = "ada"
    tab._submit()
    assert tab.mine == ["checked: t_e = 0.1, peak 50 N·m"] and CHECKING not in tab.answers.content
