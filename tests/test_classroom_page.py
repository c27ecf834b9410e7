"""The class in Debian's chromium (issue 34): the teacher's page pushes its case to five student
pages; a student's page has nothing to push with; a challenge's board on the teacher's page."""
import dataclasses
import time

import pytest
from deadlines import DEADLINE
from test_browser import browser, shot, wait_for  # noqa: F401  (fixtures and helpers)

from app.core import opening_scenario

pytestmark = pytest.mark.browser
STUDENTS = 5


def test_a_pushed_case_reaches_five_student_pages_and_no_student_page_can_push(browser):
    from app.ui.server.app import App

    app = App(port=0, teacher_token="teacher-secret-1")
    context = browser.new_context(viewport={"width": 1280, "height": 720})
    try:
        teacher = context.new_page()
        teacher.goto(app.teacher_url())
        students = []
        for _ in range(STUDENTS):
            page = context.new_page()
            page.goto(app.url)
            students.append(page)
        wait_for(lambda: len(app.sessions) == STUDENTS + 1 and all(hasattr(s, "classroom") for s in list(app.sessions.values())),
                 what="six tabs")
        assert sum(s.classroom.teacher for s in app.sessions.values()) == 1
        for page in students:  # a student's page: no control of the teacher's
            wait_for(lambda page=page: page.get_by_text("Move a gain", exact=False).count() > 0, what="a student page drawn")
            assert page.get_by_role("button", name="Send my case to every student").count() == 0
            assert page.get_by_text("The class (teacher)").count() == 0
        push = teacher.get_by_role("button", name="Send my case to every student")
        wait_for(lambda: push.is_visible(), what="the teacher's push button")
        wait_for(lambda: f"{STUDENTS}</b> student tabs" in next(s for s in app.sessions.values() if s.classroom.teacher).classroom.line.content,
                 what="the teacher's count of student tabs")
        clicked = time.monotonic()
        push.click()
        arrived, sent = {}, {}
        tabs = [s for s in app.sessions.values() if not s.classroom.teacher]
        def all_told() -> bool:
            for k, tab in enumerate(tabs):  # the server's side: the banner set for the page
                if k not in sent and tab.classroom.banner.visible:
                    sent[k] = time.monotonic() - clicked
            for k, page in enumerate(students):  # the page's side: drawn (each read costs Playwright a round trip)
                if k not in arrived and page.get_by_text("The teacher sent a case").count() > 0:
                    arrived[k] = time.monotonic() - clicked
            return len(arrived) == STUDENTS
        wait_for(all_told, what="the pushed case on every student page")
        print(f"pushed case sent to {STUDENTS} student tabs after {max(sent.values()):.2f} s, on their pages after "
              f"{max(arrived.values()):.2f} s (Chromium, 1280x720)")
        shot(students[0], "student_pushed.png", settle=0.3)
        students[0].get_by_role("button", name="Follow", exact=True).click()
        teacher_case = next(s for s in app.sessions.values() if s.classroom.teacher).runs.wanted
        students[0].bring_to_front()
        wait_for(lambda: "Sent by the teacher" in students[0].inner_text("body"), what="the followed case's line")
        followed = [s for s in app.sessions.values() if not s.classroom.teacher and s.runs.wanted == teacher_case]
        assert len(followed) >= 1
    finally:
        context.close()
        app.stop()


def test_the_teachers_board_shows_the_ranked_answers(browser):
    """Three students answer (through their tabs' sessions); the board on the teacher's page lists
    them in the class's order, the limit-breaking one absent."""
    from app.ui.server.app import App

    app = App(port=0, teacher_token="teacher-secret-1")
    context = browser.new_context(viewport={"width": 1280, "height": 720})
    base = dataclasses.replace(opening_scenario("planar_rr"), duration=2.0)
    try:
        for _ in range(3):
            context.new_page().goto(app.url)
        teacher_page = context.new_page()  # (last: the page in front, whose body Playwright reads)
        teacher_page.goto(app.teacher_url())
        wait_for(lambda: len(app.sessions) == 4 and all(hasattr(s, "classroom") for s in list(app.sessions.values())), what="four tabs")
        tabs = list(app.sessions.values())
        teacher = next(s for s in tabs if s.classroom.teacher)
        students = [s for s in tabs if not s.classroom.teacher]
        teacher.apply(base)
        assert teacher.wait_idle(DEADLINE)
        teacher.classroom._open()
        for s, (name, gains) in zip(students, {"ada": dict(k1=10.0), "bo": {}, "dee": dict(k2=120.0)}.items()):
            s.apply(dataclasses.replace(base, **gains))
            assert s.wait_idle(DEADLINE)
            s.classroom.name.value = name
            s.classroom._submit()
        wait_for(lambda: "not ranked" in students[2].classroom.answers.content and len(app.classroom.board()) == 2,
                 what="the answers checked")
        teacher_page.bring_to_front()
        names = """() => [...document.querySelectorAll('table.tsmc-table')]
            .filter(t => t.rows[0] && t.rows[0].cells[1] && t.rows[0].cells[1].textContent === 'name')
            .flatMap(t => [...t.rows].slice(1).map(r => r.cells[1].textContent))"""
        wait_for(lambda: teacher_page.evaluate(names) == ["ada", "bo"], what="the board on the teacher's page")
        shot(teacher_page, "teacher_board.png", settle=0.5)
    finally:
        context.close()
        app.stop()
