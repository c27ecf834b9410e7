"""A page session in Debian's chromium (issue 31): what a user does in a lesson, live mode, compare
and a tuning, and what the page shows while it happens — no page error on the way, the Tune
charts drawn while the search goes, a download in one click, the case line following the case."""
import time

import pytest
from deadlines import DEADLINE
from test_browser import OUT, app_page, browser, number_box, row, shot, wait_for  # noqa: F401  (fixtures and helpers)

pytestmark = pytest.mark.browser

CHARTS = """(titles) => Object.values(window.__viserTestpoints.uplots).map(({chart}) => {
    const t = chart.root.querySelector('.u-title'), r = chart.root.getBoundingClientRect();
    return {title: t ? t.textContent : '', width: Math.round(r.width), points: chart.data[0].length,
            finite: chart.data.slice(1).some(s => Array.from(s).some(Number.isFinite))};
  }).filter(c => titles.some(x => c.title.startsWith(x)))"""


def errors_of(page):
    """Collect the page's errors: uncaught exceptions and console errors (a list that fills)."""
    seen = []
    page.on("pageerror", lambda e: seen.append(f"page error: {e}"))
    page.on("console", lambda m: m.type == "error" and seen.append(f"console: {m.text}"))
    return seen


def open_tab(page, name):
    page.get_by_role("tab", name=name).click()


@pytest.mark.parametrize("app_page", [(1280, 720)], indirect=True)
def test_the_tune_charts_draw_while_the_tuning_runs(app_page):
    """The charts "Convergence" and "Every evaluation" stayed collapsed (~90 px, titles wrapped) for
    the whole tuning and drew only at its end: they were removed and added at every redraw. Now they
    are built once: while the tuning runs they have their width and their points."""
    app, page, session = app_page
    view = session.longjobs.tuner
    session.controls.duration.value = 2.0  # short runs: a tuning of a few seconds
    assert session.wait_idle(DEADLINE)
    open_tab(page, "Tune")
    view.budget.value = 400
    view.run.value = True  # the button's click, as the page sends it
    titles = ["Convergence", "Every evaluation"]

    def drawn():
        charts = page.evaluate(CHARTS, titles)
        return len(charts) == 2 and all(c["width"] >= 250 and c["points"] > 2 and c["finite"] for c in charts)

    wait_for(lambda: drawn() or view.result is not None, what="the Tune charts drawn, or the tuning's end")
    running = view.result is None
    charts = page.evaluate(CHARTS, titles)
    shot(page, "tune_while_running.png", settle=0.0)
    view.cancel.value = True
    assert running, f"the tuning ended before its charts were drawn: {charts}"
    assert all(c["width"] >= 250 for c in charts), charts


@pytest.mark.parametrize("app_page", [(1280, 720)], indirect=True)
def test_a_download_arrives_in_one_click_named_after_its_case(app_page):
    app, page, session = app_page
    from app.ui.tab.files import case_name

    page.get_by_text("Presets, sharing, downloads", exact=True).click()
    button = page.get_by_role("button", name="Download CSV (time series)")
    wait_for(lambda: button.is_visible(), what="the download button")
    with page.expect_download(timeout=1000 * DEADLINE) as info:
        button.click()
    download = info.value
    assert download.suggested_filename == case_name(session.result.scenario) + ".csv"
    assert open(download.path()).readline().startswith("t,q1,q2")


@pytest.mark.parametrize("app_page", [(1280, 720)], indirect=True)
def test_a_scripted_session_raises_no_page_error_and_the_case_line_follows(app_page):
    """Lessons, live on and off, compare with the super-twisting law, a short tuning: no page error
    and no console error on the way (every load raised a CSP EvalError; lesson changes raised
    "Tried to update non-existent component"). After a lesson the case line says the lesson's case."""
    app, page, first = app_page
    seen = errors_of(page)
    page.reload()  # a fresh load, listened to from its start
    wait_for(lambda: len(app.sessions) == 1 and first not in app.sessions.values(), what="the reloaded tab's session")
    session = next(iter(app.sessions.values()))
    assert session.wait_idle(DEADLINE)
    wait_for(lambda: "Status: ok" in page.inner_text("body"), what="the reloaded page")
    for index in (0, 1, 4):  # lessons 1, 2 and 5
        session.start_lesson(index)
        assert session.wait_idle(DEADLINE)
        line = session.controls.case_line.content
        assert f"Lesson {index + 1}" in line, line
        wait_for(lambda: f"Lesson {index + 1}:" in page.inner_text("body"), what=f"lesson {index + 1}'s case line on the page")
        if session.runs.b_side is not None:
            wait_for(lambda: session.result_b is not None, what="lesson B")
    session.reset()
    assert session.wait_idle(DEADLINE)
    wait_for(lambda: "Opening case" in page.inner_text("body"), what="the opening case's line")
    session.controls.b_controller.value = "super-twisting"  # compare with the STA
    wait_for(lambda: session.result_b is not None and session.result_b.scenario.controller == "sta", what="B = STA")
    time.sleep(1.0)  # (the page draws B)
    session.stop_compare()
    session.live.controls.switch.value = True  # live on, then off
    wait_for(lambda: session.live.on and session.live.run is not None and session.live.run.t > 1.0, what="live motion")
    session.live.controls.switch.value = False
    assert session.wait_idle(DEADLINE)
    session.controls.duration.value = 1.0
    assert session.wait_idle(DEADLINE)
    view = session.longjobs.tuner
    view.budget.value = 20
    view.run.value = True
    wait_for(lambda: view.result is not None, what="a short tuning")
    time.sleep(2.0)  # (late messages land)
    shot(page, "scripted_session_end.png", settle=0.0)
    assert not seen, "\n".join(seen[:20])


@pytest.mark.parametrize("app_page", [(1280, 720)], indirect=True)
def test_a_tuning_that_finds_nothing_says_so_and_compare_opens_the_run_tab(app_page):
    """Issue 33, in the page: a tuning that finds nothing better says so, with neither Load nor
    Compare; a tuning that finds better gains compares in the Run tab (it stayed on the Tune tab)."""
    import dataclasses

    from app.core import Constraints, Objective, robust_cases, tune

    app, page, session = app_page
    view = session.longjobs.tuner
    open_tab(page, "Tune")
    base = dataclasses.replace(session.runs.wanted, duration=1.0)
    nothing = tune(base, Objective("iae"), Constraints(peak=None), robust_cases(base, (1.0,), 1), ("k2",),
                   {"k2": (1.0, 30.0)}, budget=10, seed=0)  # k2 = 30 at the top of its range: nothing beats it
    view.started()
    view.show(nothing)
    wait_for(lambda: "no better gains than the panel's found in 10 evaluations" in page.inner_text("body"), what="the page says so")
    assert not page.get_by_role("button", name="Load the tuned gains (A)").is_visible()
    session.controls.duration.value = 1.0
    assert session.wait_idle(DEADLINE)
    view.budget.value = 20
    view.run.value = True
    wait_for(lambda: view.result is not None, what="a short tuning")
    assert view.result.improved
    button = page.get_by_role("button", name="Compare with what you had (B)")
    wait_for(lambda: button.is_visible(), what="the Compare button")
    button.click()
    run = page.locator('[data-dock-region="right"] [role="tab"]', has_text="Run").first
    wait_for(lambda: run.get_attribute("aria-selected") == "true", what="the Run tab opened")
    wait_for(lambda: session.result_b is not None, what="B, the gains before the tuning")


def readout_at(page, title, fx=0.3, fy=0.5):
    """Move the pointer over the plot titled ``title`` at (fx, fy) of its drawing area; the
    readout's lines and the chart's cursor index and x there."""
    def move() -> bool:  # (the page may build a chart anew meanwhile: found again each time)
        r = page.evaluate("""(title) => { const u = [...document.querySelectorAll('.uplot')].find(
            x => (x.querySelector('.u-title') || {}).textContent.startsWith(title));
            if (!u) return null; const o = u.querySelector('.u-over'); o.scrollIntoView({block: 'nearest'});
            const b = o.getBoundingClientRect(); return {x: b.x, y: b.y, width: b.width, height: b.height}; }""", title)
        if not r:
            return False
        for dx in (0, 1):  # (uPlot moves its cursor on a move)
            page.mouse.move(r["x"] + fx * r["width"] + dx, r["y"] + fy * r["height"])
        return page.locator(".tsmc-readout").is_visible()

    wait_for(move, what=f"the readout over {title}")
    return page.locator(".tsmc-readout").inner_text().splitlines()


@pytest.mark.parametrize("app_page", [(1920, 1080)], indirect=True)
def test_the_readout_says_the_runs_values_at_the_pointer_and_a_minus_b(app_page):
    """Issue 34: values at the pointer, per run and joint, equal to the run's arrays at that t;
    A − B in compare mode; the pointer's (e, ė) on a phase portrait."""
    import numpy as np

    from app.ui.views.series import LOG_FLOOR

    app, page, session = app_page
    wait_for(lambda: "Tracking error" in page.inner_text("body"), what="the plots")
    time.sleep(1.0)
    lines = readout_at(page, "Tracking error")
    t = float(lines[0].split("=")[1].split()[0])
    values = dict(line.split(" = ") for line in lines[1:])
    res = session.result
    for j in range(2):
        assert float(values[f"e{j + 1}"]) == pytest.approx(np.interp(t, res.t, res.e[:, j]), rel=2e-3, abs=1e-6)
    lines = readout_at(page, "Phase portrait, joint 1", 0.5, 0.5)
    assert lines[0].startswith("pointer: e = ") and "ė = " in lines[0]
    session.controls.b_controller.value = "SMC, linear surface"
    wait_for(lambda: session.result_b is not None, what="B")
    time.sleep(1.5)
    lines = readout_at(page, "Tracking error")
    values = dict(line.split(" = ") for line in lines[1:])
    assert {"e1 A", "e1 B", "e1 A − B"} <= set(values)
    assert float(values["e1 A − B"]) == pytest.approx(float(values["e1 A"]) - float(values["e1 B"]), rel=2e-3, abs=2e-6)
    # on the log plot: |e| itself (not log₁₀|e|), and |A| / |B|
    session.results.log.value = True
    wait_for(lambda: "Tracking error e = q − q_d — log scale" in page.inner_text("body"), what="the log plot")
    time.sleep(1.5)
    lines = readout_at(page, "Tracking error")
    t = float(lines[0].split("=")[1].split()[0])
    values = dict(line.split(" = ") for line in lines[1:])
    assert {"|e1 A|", "|e1 B|", "|e1 A| / |e1 B|"} <= set(values), values
    drawn = max(abs(np.interp(t, session.result.t, session.result.e[:, 0])), LOG_FLOOR)  # (the plot's floor)
    assert float(values["|e1 A|"]) == pytest.approx(drawn, rel=2e-3)
    assert float(values["|e1 A| / |e1 B|"]) == pytest.approx(float(values["|e1 A|"]) / float(values["|e1 B|"]), rel=2e-3)


@pytest.mark.parametrize("app_page", [(1280, 720)], indirect=True)
def test_presenter_mode_gives_the_3d_view_half_the_window_and_the_bench_comes_back(app_page):
    """Issue 34: presenter mode at 1280×720: the controls fold away, the 3D view takes at least
    half the width, two plots and the metric row stay, large; the lab bench comes back."""
    app, page, session = app_page
    wait_for(lambda: "Tracking error" in page.inner_text("body"), what="the plots")
    row(page, "View").get_by_role("button", name="present", exact=True).click()
    width = lambda: page.evaluate("() => document.querySelector('canvas').getBoundingClientRect().width")  # noqa: E731
    wait_for(lambda: width() >= 640, what=f"the 3D view at half the window (it is {width():.0f} px)")
    wait_for(lambda: not page.get_by_text("β1", exact=True).is_visible(), what="the controls folded away")
    shown = [kind for kind, h in session.results.plots.handles.items() if h.visible]
    assert shown == ["e", "sigma"] and page.locator(".tsmc-metrics table").is_visible()
    shot(page, "presenter_1280x720.png", settle=1.5)
    page.get_by_role("button", name="Back to the lab bench (controls)").click()
    wait_for(lambda: page.get_by_text("β1", exact=True).is_visible(), what="the controls back")
    assert all(h.visible for h in session.results.plots.handles.values())


@pytest.mark.parametrize("app_page", [(1280, 720)], indirect=True)
def test_the_plots_save_as_a_png_and_an_svg_a_slide_tool_opens(app_page):
    """Issue 34: only the 3D canvas could be saved. The plots on show save as one PNG (decodes,
    not blank) and one SVG (XML with each plot's title, ticks and a polyline per curve)."""
    import io
    import xml.etree.ElementTree as ET

    from PIL import Image

    from app.ui.tab.files import case_name

    app, page, session = app_page
    wait_for(lambda: "Tracking error" in page.inner_text("body"), what="the plots")
    folder = page.get_by_text("Save the plots for slides (PNG, SVG)", exact=True)
    folder.scroll_into_view_if_needed()
    folder.click()
    name = case_name(session.result.scenario) + "_plots"
    files = {}
    for kind in ("PNG", "SVG"):
        button = page.get_by_role("button", name=kind, exact=True)
        wait_for(lambda: button.is_visible(), what=f"the {kind} button")
        with page.expect_download(timeout=1000 * DEADLINE) as info:
            button.click()
        assert info.value.suggested_filename == f"{name}.{kind.lower()}"
        files[kind] = open(info.value.path(), "rb").read()
    image = Image.open(io.BytesIO(files["PNG"])).convert("L")
    assert image.width > 300 and image.height > 4 * 150  # the four time plots and two phase portraits, stacked
    assert len(set(image.tobytes())) > 16  # not blank: curves, ticks and text in several greys
    OUT.mkdir(exist_ok=True)
    (OUT / "slide_plots.png").write_bytes(files["PNG"])  # for a person to look at
    svg = ET.fromstring(files["SVG"])
    ns = {"s": "http://www.w3.org/2000/svg"}
    texts = [t.text or "" for t in svg.iter("{http://www.w3.org/2000/svg}text")]
    assert any(t.startswith("Tracking error") for t in texts) and any(t.startswith("Phase portrait") for t in texts)
    lines = svg.findall(".//s:polyline", ns)
    assert len(lines) >= 12 and all(len(p.get("points").split()) >= 2 for p in lines)
    # in the column's order (the time plots, then the second column's phase portraits), each with a legend
    titles = [t for t in texts if t.startswith(("Tracking error", "Sliding variable", "Torque", "Joint angle", "Phase portrait"))]
    kinds = [next(k for k, prefix in enumerate(("Tracking", "Sliding", "Torque", "Joint", "Phase")) if t.startswith(prefix))
             for t in titles]
    assert kinds == sorted(kinds) and len(set(kinds)) == 5, titles
    legends = [t.text for t in svg.iter("{http://www.w3.org/2000/svg}text") if t.get("class") == "legend"]
    assert len(legends) >= 6 and any("ė" in x for x in legends), legends


PIN_SERIES = """() => Object.values(window.__viserTestpoints.uplots).map(({chart}) => {
    const t = chart.root.querySelector('.u-title');
    return {title: t ? t.textContent : '', pins: chart.series.filter(s => (s.label || '').startsWith('pin ')).length};
  })"""


@pytest.mark.parametrize("app_page", [(1280, 720)], indirect=True)
def test_six_pinned_runs_are_drawn_on_the_page_with_their_legend(app_page):
    """Issue 34: a β sweep by hand, six runs pinned: every time plot draws them (two joints each)
    and the legend says what each changes of the first."""
    app, page, session = app_page
    for b in (15.0, 5.0, 8.0, 11.0, 20.0, 25.0):
        session.controls.beta[0].value = b
        assert session.wait_idle(DEADLINE)
        session._pin()
    assert len(session.pins.runs) == 6

    def drawn():
        charts = {c["title"]: c["pins"] for c in page.evaluate(PIN_SERIES)}
        return [t for t, n in charts.items() if not t.startswith("Phase") and n == 12]

    wait_for(lambda: len(drawn()) >= 4, what="six pinned runs on every time plot")
    body = page.inner_text("body")
    assert "pin 1: the first pinned run: β 15" in body and "pin 6: β" in body, body[:2000]
    shot(page, "pinned_six.png", settle=0.5)
