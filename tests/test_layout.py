"""The one- or two-column choice of the results (app.ui.results.wants_wide), from the 3D canvas's
width as the page reports it. Window widths below: 360 px control column, 470 px per results
column (normal size), 480 px (projector): app.ui.style.SIZES."""
import time
import types

import pytest
from deadlines import DEADLINE

from app.ui import session as module
from app.ui.results import wants_wide
from app.ui.style import SIZES
from app.ui.server import App


def canvas(window: int, columns: int, size: str = "normal") -> int:
    assert SIZES["normal"][1:] == (470, 360) and SIZES["projector"][1:] == (480, 360)  # what the windows below assume
    return window - SIZES[size][2] - columns * SIZES[size][1]


@pytest.mark.parametrize("window, wide", [(1280, False), (1700, False), (1799, False), (1800, True), (1920, True), (2560, True)])
def test_a_one_column_tab_goes_wide_from_1800_px(window, wide):
    assert wants_wide(canvas(window, 1), wide=False) is wide


@pytest.mark.parametrize("window, wide", [(1920, True), (1800, True), (1700, True), (1699, False), (1280, False)])
def test_a_two_column_tab_stays_wide_down_to_1700_px(window, wide):
    assert wants_wide(canvas(window, 2), wide=True) is wide


def test_a_squeezed_canvas_ends_a_wrong_two_column_layout():
    """At 1280 px the page keeps the canvas at ~307 px and shrinks the columns instead (seen in
    Chromium): canvas + the widths asked for would claim a 1607 px window and keep two columns."""
    assert wants_wide(307, wide=True) is False


def test_the_projector_size_needs_a_wider_window():
    assert wants_wide(canvas(1800, 1, "projector"), wide=False, size="projector") is False
    assert wants_wide(canvas(1840, 1, "projector"), wide=False, size="projector") is True
    # no flapping: a window that went wide stays wide in the layout it then has
    for size in ("normal", "projector"):
        for window in range(1200, 2600, 10):
            if wants_wide(canvas(window, 1, size), wide=False, size=size):
                assert wants_wide(canvas(window, 2, size), wide=True, size=size)


def test_a_page_that_reports_late_still_gets_its_layout_from_the_docked_canvas(monkeypatch):
    """A busy machine: the page first reports its canvas 10 s after the tab opened, first the
    undocked canvas (the whole 1280 px window), 1 s later the docked one (450 px). The layout is
    decided at the end of the early window counted from that first report, on the narrowest
    report: one column (counted from the tab's opening, the window was over and the undocked
    width alone chose two columns, with the 3D view hidden, until the next report)."""
    app = App(port=0)
    s = module.Session(app.server)
    try:
        assert s.wait_idle(DEADLINE)
        now = [time.monotonic() + 10.0]
        monkeypatch.setattr(module, "time", types.SimpleNamespace(monotonic=lambda: now[0]))
        s._viewport(1280)
        assert s._layout_timer.interval >= module.EARLY - 1e-9  # not decided on the undocked width
        now[0] += 1.0
        s._viewport(1280 - 360 - 470)
        s._layout_timer.cancel()
        s._relayout()  # what the timer does when it fires
        assert s.results.wide is False
        now[0] += module.EARLY + 5.0  # later, the last report counts: a window made wider goes wide
        s._viewport(2560 - 360 - 470)
        assert s._layout_timer.interval == 0.5
        s._layout_timer.cancel()
        s._relayout()
        assert s.results.wide is True
    finally:
        s.close()
        app.stop()



def test_the_column_width_is_sent_again_after_a_layout_change_whether_the_page_reports_or_not(session):
    """Issue 22: the results column was left at the ~240 px share it had beside a second column
    removed at the tab's start (the page reported its canvas before it applied the width, and
    had nothing more to report). After a layout change the width is sent again at 1, 3 and 6 s
    (module.results.RESENDS), with no canvas report at all."""
    from deadlines import wait

    from app.ui import results as results_module

    sent = []
    panel = session.results.panel
    real = panel.set_width
    panel.set_width = lambda w: (sent.append(w), real(w))
    with session.results.lock:
        session.results.set_wide(True)
        session.results.set_wide(False)
    start = len(sent)
    assert wait(lambda: len(sent) >= start + len(results_module.RESENDS))
    assert sent[start:] == [SIZES["normal"][1]] * len(results_module.RESENDS)
    # two columns get no timed resends: a region width sent before the page has docked the second
    # column keeps an uneven share (seen in ci-fresh at 1920x1080); their widths come once, docked
    sent.clear()
    with session.results.lock:
        session.results.set_wide(True)
    time.sleep(max(results_module.RESENDS) + 1.0)  # (waits for something that must not come)
    assert sent == [300]
    with session.results.lock:
        session.results.set_wide(False)
