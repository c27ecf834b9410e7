"""A tab's layout is decided once, at connect, from the window the page reports with its websocket
request (app.ui.web.page, app.ui.tab.layout), and nothing is docked or undocked later. Window
widths below: 360 px control column, 470 px per results column (normal size), 480 px (projector):
app.ui.views.style.SIZES. The browser half (the page's script, the columns as the page draws them,
under load) is in tests/test_browser.py and tests/test_page_under_load.py."""
import gzip

import pytest
from websockets.datastructures import Headers
from websockets.http11 import Response

from app.ui.tab.layout import NARROW_VIEW, WIDE, layout_for
from app.ui.views.style import SIZES
from app.ui.web.page import MARKER, PAGE_SCRIPT, inject, patch_page, window_of


def test_the_sizes_assumed_below():
    assert SIZES["normal"][1:] == (470, 360) and SIZES["projector"][1:] == (480, 360)


@pytest.mark.parametrize("window, wide", [((1280, 720), False), ((1366, 768), False), ((1799, 1000), False),
                                          ((1800, 1000), True), ((1920, 1080), True), ((2560, 1440), True), (None, False)])
def test_a_window_from_1800_px_gets_the_second_results_column(window, wide):
    assert layout_for(window).wide is wide
    if wide:  # the 3D view keeps at least 500 px beside the controls and both results columns
        assert layout_for(window).view("normal") >= WIDE - 360 - 2 * 470 == 500


def test_the_3d_views_width_and_when_its_panel_folds():
    assert layout_for((1280, 720)).view("normal") == 1280 - 360 - 470
    assert layout_for((1280, 720)).narrow_view("normal") and layout_for((1280, 720)).narrow_view("projector")
    assert layout_for((1920, 1080)).view("projector") == 1920 - 360 - 2 * 480
    assert not layout_for((1600, 900)).narrow_view("normal")  # 770 px
    assert layout_for(None).view("normal") is None and not layout_for(None).narrow_view("normal")
    assert NARROW_VIEW == 600


@pytest.mark.parametrize("path, window", [
    ("/?window=1280x720", (1280, 720)),
    ("/preset/abc?token=T0k3n-secret&window=1920x1080", (1920, 1080)),
    ("/", None), ("/?window=", None), ("/?window=1280", None), ("/?window=12x720", None),  # too small to believe
    ("/?window=1280x720&window=1920x1080", None), ("/?window=99999x720", None), ("/?window=-1x720", None),
    ("/?window=1e3x720", None), ("/?window=1280x720x3", None),
])
def test_the_window_a_page_sends_is_read_or_refused(path, window):
    assert window_of(path) == window


def _page(body: bytes, zipped: bool) -> Response:
    payload = gzip.compress(body) if zipped else body
    headers = Headers({"Content-Type": "text/html; charset=utf-8", "Content-Length": str(len(payload)),
                       "Content-Encoding": "gzip" if zipped else "identity"})
    return Response(200, "OK", headers, payload)


@pytest.mark.parametrize("zipped", [False, True])
def test_the_page_gets_its_script_first_in_its_head_and_other_answers_pass(zipped):
    html = b"<!doctype html><html><head><meta charset='utf-8'><script data-p='loader'></script></head><body></body></html>"
    response = _page(html, zipped)
    patch_page(response)
    body = gzip.decompress(response.body) if zipped else response.body
    assert int(response.headers["Content-Length"]) == len(response.body)
    assert body.index(PAGE_SCRIPT.encode()) < body.index(b"data-p='loader'")  # before viser's loader runs
    assert body.startswith(b"<!doctype html><html><head>" + MARKER) and inject(body) == body  # once only
    other = Response(200, "OK", Headers({"Content-Type": "application/javascript", "Content-Length": "2"}), b"{}")
    patch_page(other)
    assert other.body == b"{}"
    missing = Response(404, "NOT FOUND", Headers(), b"")
    patch_page(missing)
    assert missing.body == b""


def test_the_plots_take_their_height_from_the_window():
    """The e and σ plots fit under the status, metric row and legend of a 720 px window; the four
    time plots fit the first of two columns of a 1080 px one (the browser tests check the page)."""
    assert 450 + 2 * layout_for((1280, 720)).plot_height() <= 720
    assert 400 + 4 * (layout_for((1920, 1080)).plot_height() + 48) <= 1080
    assert layout_for(None).plot_height() is None
    assert 100 <= layout_for((800, 400)).plot_height() <= layout_for((1366, 1000)).plot_height() <= 200
