"""The one- or two-column choice of the results (app.ui.results.wants_wide), from the 3D canvas's
width as the page reports it. Window widths below: 360 px control column, 470 px per results
column (normal size), 560 px (projector)."""
import pytest

from app.ui.results import wants_wide


def canvas(window: int, columns: int, size: str = "normal") -> int:
    return window - 360 - columns * {"normal": 470, "projector": 560}[size]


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
    assert wants_wide(canvas(1920, 1, "projector"), wide=False, size="projector") is False
    assert wants_wide(canvas(2100, 1, "projector"), wide=False, size="projector") is True
    # no flapping: a window that went wide stays wide in the layout it then has
    for size in ("normal", "projector"):
        for window in range(1200, 2600, 10):
            if wants_wide(canvas(window, 1, size), wide=False, size=size):
                assert wants_wide(canvas(window, 2, size), wide=True, size=size)
