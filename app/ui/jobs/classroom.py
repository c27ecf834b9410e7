"""The class of one server process (issue 34): the teacher's pushed case, the open challenge, its
answers and their ranking. One :class:`Classroom` per :class:`~app.ui.server.app.App`, shared by
its tabs; what a tab shows of it is :mod:`app.ui.tab.classroom`.

Decisions:

* **Roles.** A tab is the teacher's when its page was opened with the teacher token (the
  server's ``--teacher-token``); only such a tab is given the controls that push a case, open or
  end a challenge and export the board, and :meth:`Classroom.push` / :meth:`open` / :meth:`end`
  refuse any other tab (:class:`NotTeacher`), so a student's page — or a raw websocket client —
  has nothing to press and nothing it sends reaches them.
* **One class per process.** With several app processes behind a proxy each process has its own
  class: the teacher's tab reaches the students served by the same process (docs/serving.md says
  so; a sticky proxy keeps a tab on one process).
* **Answers.** A student answers with a display name (no account) and the gains of their panel;
  each answer is re-run with the accurate integrator on the shared scheduler (``check``
  priority, behind interactive runs) and scored (:func:`app.core.score`). At most
  :data:`MAX_ANSWERS` answers per tab per challenge, one checking at a time; a display name
  belongs to the tab that used it first, also once it has closed (nobody takes over a departed
  student's line on the board); a name's newer answer replaces its older one on the board (so
  the board has one line per student). A student is a tab, not an address: a class behind one
  NAT address (a school network, a cloud host) is one address, and would share five answers
  and one name space. So a reload is a new tab, with a new name and five answers of its own:
  the cap bounds the checks a tab can queue, it is not a rule of the game.
* **Secrecy.** While the challenge is open a student's tab sees only their own answers and their
  rank; the gains of the others are on the teacher's board only, and on every tab's board once
  the challenge has ended (by the teacher, or at its deadline).
"""
from __future__ import annotations

import csv
import io
import logging
import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

from ...core import CONTROLLER_FIELDS, Challenge, Result, Scenario, Score, display_name, entry_case, score, simulate_accurate
from .scheduler import Job, Scheduler

LOG = logging.getLogger("tsmc-lab")
MAX_ANSWERS = 5  # answers one tab may give to one challenge
MAX_MINUTES = 180.0  # the longest challenge


class NotTeacher(PermissionError):
    """A tab that is not the teacher's asked for the teacher's part."""


@dataclass
class Answer:
    """One student's answer on the board: ``name``, the checked ``case``, its :class:`Score`,
    when it came (time.time())."""

    name: str
    case: Scenario
    score: Score
    at: float


@dataclass
class Listener:
    """What a tab is told: ``case(sc)`` (a pushed case), ``challenge()`` (opened, ended or a new
    answer on the board) — both called in a thread of the class, never under its lock."""

    teacher: bool
    case: Callable[[Scenario], None]
    changed: Callable[[], None]


@dataclass
class Open:
    """The challenge on, its answers by name and the tabs that own the names."""

    challenge: Challenge
    deadline: float  # time.time() at which it ends
    answers: dict[str, Answer] = field(default_factory=dict)
    owner: dict[str, Any] = field(default_factory=dict)  # name -> the tab that used it first
    given: dict[Any, int] = field(default_factory=dict)  # tab -> answers given
    checking: set = field(default_factory=set)  # tabs with an answer being checked
    refused: int = 0  # answers checked and not ranked (a limit broken, not settled)
    ended: bool = False

    def state(self) -> str:
        """"ended", or "open, N min left" (rounded to the minute), for the tabs' lines."""
        return "ended" if self.ended else f"open, {max(0.0, self.deadline - time.time()) / 60.0:.0f} min left"


class Classroom:
    """The class: the listening tabs, the teacher's pushes, the challenge (see the module
    docstring). ``scheduler`` checks the answers."""

    def __init__(self, scheduler: Scheduler):
        self.scheduler = scheduler
        self.lock = threading.Lock()
        self.tabs: dict[Any, Listener] = {}
        self.current: Open | None = None
        self._timer: threading.Timer | None = None
        self.pushed = 0  # cases pushed so far (for the teacher's line)

    # ---- tabs --------------------------------------------------------------------------------
    def join(self, tab: Any, listener: Listener) -> None:
        with self.lock:
            self.tabs[tab] = listener
        self._tell(lambda t: t.changed(), lambda t: t.teacher)  # (the teacher's count of tabs)

    def leave(self, tab: Any) -> None:
        with self.lock:
            self.tabs.pop(tab, None)
            on = self.current
            if on is not None:
                on.checking.discard(tab)  # (its check is cancelled below)
        self.scheduler.cancel((self, tab))
        self._tell(lambda t: t.changed(), lambda t: t.teacher)

    def students(self) -> int:
        with self.lock:
            return sum(not t.teacher for t in self.tabs.values())

    def _teacher(self, tab: Any) -> None:
        with self.lock:
            listener = self.tabs.get(tab)
        if listener is None or not listener.teacher:
            raise NotTeacher("only the teacher's tab can do this (the page opened with the teacher's address)")

    def _tell(self, what: Callable[[Listener], None], who: Callable[[Listener], bool] = lambda t: True) -> None:
        """Call ``what`` for each listening tab ``who`` picks, in a thread of the class."""
        with self.lock:
            listeners = [t for t in self.tabs.values() if who(t)]
        def run() -> None:
            for t in listeners:
                try:
                    what(t)
                except Exception:  # (a tab that is closing): logged, the others are told
                    LOG.exception("a tab of the class could not be told")
        threading.Thread(target=run, name="classroom-tell", daemon=True).start()

    # ---- the teacher -------------------------------------------------------------------------
    def push(self, tab: Any, sc: Scenario) -> int:
        """Send ``sc`` to every student tab; how many were sent it. NotTeacher for another tab."""
        self._teacher(tab)
        with self.lock:
            self.pushed += 1
        self._tell(lambda t: t.case(sc), lambda t: not t.teacher)
        return self.students()

    def open(self, tab: Any, challenge: Challenge, minutes: float) -> None:
        """Open ``challenge`` for ``minutes`` (ending the one on, if any)."""
        self._teacher(tab)
        if not (isinstance(minutes, (int, float)) and math.isfinite(minutes) and 0 < minutes <= MAX_MINUTES):
            raise ValueError(f"minutes: more than 0 and at most {MAX_MINUTES:g}, got {minutes!r}")
        with self.lock:
            if self._timer is not None:
                self._timer.cancel()
            self.current = Open(challenge, time.time() + 60.0 * minutes)
            self._timer = threading.Timer(60.0 * minutes, self._expire)
            self._timer.daemon = True
            self._timer.start()
        self._tell(lambda t: t.changed())

    def end(self, tab: Any) -> None:
        """End the challenge on: every tab sees the final board."""
        self._teacher(tab)
        self._expire()

    def _expire(self) -> None:
        with self.lock:
            if self.current is None or self.current.ended:
                return
            self.current.ended = True
            if self._timer is not None:
                self._timer.cancel()
        self._tell(lambda t: t.changed())

    # ---- the students ------------------------------------------------------------------------
    def submit(self, tab: Any, name: str, answer: Scenario, said: Callable[[str], None]) -> str:
        """Check ``answer`` (the tab's panel) under ``name``; ``said(text)`` tells the tab what
        came of it when its check is in; the display name it goes under. ValueError, in words,
        for an answer refused before it runs."""
        name = display_name(name)
        with self.lock:
            on = self.current
            if on is None or on.ended:
                raise ValueError("no challenge is open")
            if on.owner.get(name, tab) is not tab:
                raise ValueError(f"the name {name!r} is taken by another tab: choose another")
            if tab in on.checking:
                raise ValueError("your last answer is still being checked")
            if on.given.get(tab, 0) >= MAX_ANSWERS:
                raise ValueError(f"{MAX_ANSWERS} answers is the most one tab may give to a challenge")
            case = entry_case(on.challenge, answer)
            on.owner[name] = tab
            on.given[tab] = on.given.get(tab, 0) + 1
            on.checking.add(tab)
        def done(_job: Job, res: Result) -> None:
            with self.lock:
                on.checking.discard(tab)
                s = score(on.challenge, res)
                if s.ok and not on.ended:
                    on.answers[name] = Answer(name, case, s, time.time())
                elif not s.ok:
                    on.refused += 1
            said(self.verdict(s))
            self._tell(lambda t: t.changed())
        def failed(_job: Job, exc: str) -> None:
            with self.lock:
                on.checking.discard(tab)
            said(f"your answer could not be checked: {exc}")
        self.scheduler.submit(Job((self, tab), "check", case, done, on_error=failed, remote=(simulate_accurate, (case,))))
        return name

    def verdict(self, s: Score) -> str:
        """What a student is told of their checked answer."""
        if not s.ok:
            return f"not ranked: {s.why}"
        ch = self.current.challenge if self.current else None
        what = ch.goal if ch else ""
        reached = ""
        if ch is not None and ch.target is not None:
            reached = " — under the target!" if s.reached else f" — the target {ch.target:g} is not reached yet"
        return f"checked: {what} = {s.value:.4g}, peak {s.peak:.4g} N·m{reached}"

    # ---- the board ---------------------------------------------------------------------------
    def board(self) -> list[Answer]:
        """The ranked answers, best first (ties: the earlier answer first)."""
        with self.lock:
            on = self.current
            answers = list(on.answers.values()) if on else []
        return sorted(answers, key=lambda a: (a.score.value, a.at))

    def csv(self) -> str:
        """The board as CSV: rank, name, goal value, peak, reached, the gains (a per-joint gain a
        column per joint: ``k1_1``, ``k1_2``, …, so that a spreadsheet can sort and plot them),
        time (UTC)."""
        out = io.StringIO()
        on = self.current
        if on is None:
            return ""
        base = on.challenge.base
        columns: list[tuple[str, int | None]] = []  # (field, joint; None: one value)
        for f in CONTROLLER_FIELDS[base.controller]:
            value = getattr(base, f)
            columns += [(f, j) for j in range(len(value))] if isinstance(value, (tuple, list)) else [(f, None)]
        w = csv.writer(out)
        w.writerow(["rank", "name", on.challenge.goal, "peak_N_m", "reached_target",
                    *[f if j is None else f"{f}_{j + 1}" for f, j in columns], "time_utc"])
        for k, a in enumerate(self.board()):
            w.writerow([k + 1, safe_cell(a.name), f"{a.score.value:.6g}", f"{a.score.peak:.6g}", a.score.reached,
                        *[gain_text(getattr(a.case, f) if j is None else getattr(a.case, f)[j]) for f, j in columns],
                        time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(a.at))])
        return out.getvalue()

    def close(self) -> None:
        with self.lock:
            if self._timer is not None:
                self._timer.cancel()


def gain_text(value: Any, short: bool = False) -> str:
    """A gain as the board writes it: a number, or per joint joined by spaces; ``short`` (on the
    page): four digits, and one number when every joint has the same."""
    form = "{:.4g}" if short else "{:g}"
    if isinstance(value, (tuple, list)):
        if short and len(set(value)) == 1:
            return form.format(value[0])
        return " ".join(form.format(v) for v in value)
    return form.format(value) if isinstance(value, (int, float)) else str(value)


def safe_cell(text: str) -> str:
    """A display name as a CSV cell a spreadsheet will not run as a formula (=, +, -, @ first)."""
    return "'" + text if text[:1] in "=+-@\t\r" else text
