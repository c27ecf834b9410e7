"""What one tab shows of the class (issue 34; the class itself: :mod:`app.ui.jobs.classroom`).

* **The teacher's tab** (opened with the teacher's address) has a folder "The class (teacher)"
  under the header: how many student tabs are connected, *Send my case to every student*, a
  challenge form (goal, target, peak limit, minutes) with *Open* and *End*, the live board of
  ranked answers with each student's gains, and *Download the board (CSV)*.
* **A student's tab** is told of a pushed case by a line under its status ("The teacher sent a
  case: …") with *Follow* (the case is applied, its case line says "Sent by the teacher") and
  *Keep mine*; of an open challenge by a folder under the header: its words and deadline, a
  display name, *Submit my gains* and the checks of its own answers; the class's board only
  once the challenge has ended.

Refusals (a student's name taken, too many answers, another robot) are said in the tab's alerts.
"""
from __future__ import annotations

import html
import threading
import time
from typing import Any

from ...core import CONTROLLER_FIELDS, GOALS, PEAK_OF, Challenge, Scenario, describe
from ..views.callbacks import on
from ..jobs.classroom import MAX_ANSWERS, MAX_MINUTES, Classroom, Listener, NotTeacher, gain_text

CHECKING = "checking your gains with the accurate integrator…"
SYMBOLS = {"beta": "β", "gamma": "γ", "rho": "ρ", "lam": "λ", "sta_alpha": "α", "sta_beta": "β_STA"}  # the board's headers
GOAL_WORDS = {f"{words} ({unit})": key for key, (words, unit) in GOALS.items()}
PEAK_WORDS = {words: key for key, (_metric, words) in PEAK_OF.items()}


class ClassPanel:
    """The class's part of one tab ``session`` (a :class:`~app.ui.tab.session.Session`): the
    teacher's controls when ``teacher``, else a student's."""

    def __init__(self, session: Any, classroom: Classroom, teacher: bool):
        self.session, self.classroom, self.teacher = session, classroom, teacher
        gui, c, r = session.gui, session.controls, session.results
        self.sent: Scenario | None = None
        self.mine: list[str] = []  # what this tab was told of its own answers, newest last
        self._mine_lock = threading.Lock()
        self.my_name = ""  # the display name of its last answer
        place = getattr(c.case_line, "order", 0.0) + 0.5
        if teacher:
            with gui.add_folder("The class (teacher)", expand_by_default=True, order=place):
                self.line = gui.add_html("")
                self.push = gui.add_button("Send my case to every student", hint="each student tab is asked to follow it "
                                           "or keep its own case")
                with gui.add_folder("Challenge", expand_by_default=False):
                    self.goal = gui.add_dropdown("Goal (smallest wins)", tuple(GOAL_WORDS), initial_value=tuple(GOAL_WORDS)[0])
                    self.target = gui.add_number("Target (0: none)", 0.2, min=0.0, max=1e6, step=0.01)
                    self.peak = gui.add_number("Peak |τ| ≤ N·m (0: none)", 100.0, min=0.0, max=1e6, step=1.0)
                    self.peak_of = gui.add_dropdown("Peak of", tuple(PEAK_WORDS), initial_value=tuple(PEAK_WORDS)[0])
                    self.minutes = gui.add_number("Minutes", 10.0, min=1.0, max=MAX_MINUTES, step=1.0)
                    self.start = gui.add_button("Open the challenge on my case", hint="the situation and the controller "
                                                "of the case on show; students bring their gains")
                    self.stop = gui.add_button("End the challenge", hint="every tab then sees the final board")
                self.state = gui.add_html("")
                self.board = gui.add_html("")
                self.csv = gui.add_button("Download the board (CSV)")
            on(self.push, lambda _e: self._push())
            on(self.start, lambda _e: self._open())
            on(self.stop, lambda _e: self._refused("Challenge not ended", lambda: classroom.end(session)))
            on(self.csv, lambda _e: self._download())
        else:
            with r.run_tab:
                self.banner = gui.add_html("", visible=False, order=getattr(r.status, "order", 0.0) + 0.5)
                self.follow = gui.add_button_group("The teacher's case", ("Follow", "Keep mine"), visible=False,
                                                   order=getattr(r.status, "order", 0.0) + 0.6)
            self.folder = gui.add_folder("Challenge from the teacher", expand_by_default=True, visible=False, order=place)
            with self.folder:
                self.words = gui.add_html("")
                self.name = gui.add_text("Your display name", "", hint="any name, no account: the class sees it on the board")
                self.submit = gui.add_button(f"Submit my gains (at most {MAX_ANSWERS})", hint="your panel's gains, "
                                             "run by the server with the accurate integrator in the challenge's situation")
                self.answers = gui.add_html("")
            on(self.follow, lambda event: self._follow(event.target.value == "Follow"))
            on(self.submit, lambda _e: self._submit())
        classroom.join(session, Listener(teacher, self._case_sent, self.refresh))
        self.refresh()

    # ---- the teacher -------------------------------------------------------------------------
    def _refused(self, title: str, act: Any) -> bool:
        try:
            act()
            return True
        except (NotTeacher, ValueError) as exc:
            self.session.on_error(title, str(exc))
            return False

    def _push(self) -> None:
        sc = self.session.runs.wanted
        if sc is None:
            self.session.on_error("Not sent", "no case on show yet")
            return
        self._refused("Not sent", lambda: self.classroom.push(self.session, sc))
        self.refresh()

    def _open(self) -> None:
        sc = self.session.runs.wanted
        if sc is None:
            self.session.on_error("Challenge not opened", "no case on show yet")
            return
        def go() -> None:
            target, peak = float(self.target.value), float(self.peak.value)
            challenge = Challenge(sc, GOAL_WORDS[self.goal.value], target or None, peak or None, PEAK_WORDS[self.peak_of.value])
            self.classroom.open(self.session, challenge, float(self.minutes.value))
        self._refused("Challenge not opened", go)

    def _download(self) -> None:
        client = self.session.target
        text = self.classroom.csv()
        if text and hasattr(client, "send_file_download"):
            client.send_file_download(f"tsmc_challenge_{time.strftime('%Y%m%d_%H%M')}.csv", text.encode(), save_immediately=True)

    # ---- a student ---------------------------------------------------------------------------
    def _case_sent(self, sc: Scenario) -> None:
        self.sent = sc
        self.banner.content = (f'<div class="tsmc-sent"><b>The teacher sent a case</b>: '
                               f"{html.escape(describe(sc))}</div>")
        self.banner.visible = self.follow.visible = True

    def not_teacher(self) -> None:
        """Say, until the tab closes, that its address's teacher token is not this server's."""
        self.banner.content = ('<div class="tsmc-alert"><b>Not the teacher\'s tab</b>: the teacher token of this '
                               "address is not this server's: this tab is a student's.</div>")
        self.banner.visible = True

    def _follow(self, follow: bool) -> None:
        sc, self.sent = self.sent, None
        self.banner.visible = self.follow.visible = False
        if follow and sc is not None:
            self.session.apply(sc, "teacher")

    def _submit(self) -> None:
        sc = self.session.runs.wanted
        if sc is None:
            self.session.on_error("Not submitted", "no case on show yet")
            return
        def said(text: str | None) -> None:  # (from this thread, and from the check's worker)
            with self._mine_lock:
                kept = [t for t in self.mine if t != CHECKING]  # (the check's result replaces its "checking…")
                self.mine = (kept + ([] if text is None else [text]))[-MAX_ANSWERS:]
            self.refresh()
        def submit() -> None:
            self.my_name = self.classroom.submit(self.session, self.name.value, sc, said)
        with self._mine_lock:
            earlier = CHECKING in self.mine  # an earlier answer's check is still running
        said(CHECKING)  # before the submit: a verdict that comes at once replaces it (it stayed after one)
        if not self._refused("Not submitted", submit) and not earlier:
            said(None)  # refused before it ran: no "checking…" of its own

    # ---- both --------------------------------------------------------------------------------
    def refresh(self) -> None:
        """Draw what the tab may see of the class now."""
        on = self.classroom.current
        if self.teacher:
            n = self.classroom.students()
            self.line.content = (f"<b>{n}</b> student tab{'s' if n != 1 else ''} connected · "
                                 f"{self.classroom.pushed} case{'s' if self.classroom.pushed != 1 else ''} sent")
            if on is None:
                state = "no challenge yet"
            else:
                state = f"<b>{on.state()}</b>" + (
                    f" · {len(on.answers)} ranked, {on.refused} answer{'s' if on.refused != 1 else ''} not ranked "
                    "(a limit broken or not settled)")
            self.state.content = f"Challenge: {state}"
            self.board.content = self._board() if on is not None else ""
            self.stop.visible = on is not None and not on.ended
            self.csv.visible = on is not None
            return
        if on is None:
            self.folder.visible = False
            return
        self.words.content = f"<b>Challenge</b> ({on.state()}): {html.escape(on.challenge.words())}"
        mine = "".join(f"<div>{html.escape(t)}</div>" for t in self.mine)
        board = self.classroom.board()
        rank = next((k + 1 for k, a in enumerate(board) if a.name == self.my_name), None)
        if rank is not None:  # (the rank now: others' answers move it)
            mine += f"<div><b>your rank now: {rank} of {len(board)}</b></div>"
        self.answers.content = mine + (self._board() if on.ended else "")
        self.submit.disabled = on.ended
        self.folder.visible = True  # (last: what it shows is in place)

    def _board(self) -> str:
        """The ranked answers as an HTML table (names escaped)."""
        on = self.classroom.current
        if on is None:
            return ""
        rows = self.classroom.board()
        if not rows:
            return "<i>no answer checked yet</i>"
        goal = on.challenge.goal
        fields = CONTROLLER_FIELDS[on.challenge.base.controller]
        head = "".join(f"<th>{h}</th>" for h in ["#", "name", goal, "peak", *(SYMBOLS.get(f, f) for f in fields)])
        body = "".join(
            "<tr>" + "".join(f"<td>{x}</td>" for x in [k + 1, html.escape(a.name), f"{a.score.value:.4g}" + (" ✓" if a.score.reached else ""),
                                                     f"{a.score.peak:.4g}", *[gain_text(getattr(a.case, f), short=True) for f in fields]]) + "</tr>"
            for k, a in enumerate(rows))
        return f'<table class="tsmc-table"><tr>{head}</tr>{body}</table>'

    def close(self) -> None:
        self.classroom.leave(self.session)
