"""End-to-end in Debian's chromium (Playwright, no browser download). Screenshots go to
``test-output/`` at the top of the repository, for a person to look at."""
import pathlib
import shutil
import threading
import time

import numpy as np
import pytest
from deadlines import DEADLINE
from viser._gui_handles import GuiDropdownHandle

pytestmark = pytest.mark.browser

OUT = pathlib.Path(__file__).resolve().parents[1] / "test-output"
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--no-first-run", "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
]


def wait_for(cond, timeout=DEADLINE, what="condition"):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    assert pathlib.Path(CHROMIUM).exists(), "Debian's chromium is required (apt-get install chromium)"
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


@pytest.fixture()
def app_page(browser, request):
    from app.ui.server.app import App

    app = App(port=0)
    size = getattr(request, "param", (1500, 950))
    page = browser.new_page(viewport={"width": size[0], "height": size[1]})
    page.goto(app.url)
    wait_for(lambda: "Connecting" not in page.inner_text("body"), what="the page to connect")
    wait_for(lambda: len(app.sessions) == 1, what="a session")
    session = next(iter(app.sessions.values()))
    assert session.wait_idle(DEADLINE)
    yield app, page, session
    page.close()
    app.stop()


def row(page, label):
    """The Flex-root row that holds a viser control's label and its inputs."""
    return page.get_by_text(label, exact=True).locator("xpath=ancestor::*[contains(@class, 'Flex-root')][1]")


def number_box(page, label):
    """The number input of a viser slider: the non-hidden input in the label's row."""
    return row(page, label).locator("input:not([type=hidden])").last


def type_number(page, label, text):
    """Type ``text`` into a control's number box and confirm it, as a user would."""
    box = number_box(page, label)
    box.fill(text)
    box.press("Enter")


def choose(page, label, option):
    """Pick ``option`` in a viser dropdown (a Mantine combobox)."""
    row(page, label).get_by_role("combobox").click()
    page.get_by_role("option", name=option).click()


def shot(page, name, settle=1.0):
    """Save a screenshot under test-output/ for a person to look at."""
    OUT.mkdir(exist_ok=True)
    time.sleep(settle)
    page.screenshot(path=str(OUT / name))


def box_of(page, locator):
    """The box of the first element of ``locator`` in viewport pixels, as the page lays it out
    (getBoundingClientRect: nothing is scrolled into view)."""
    assert locator.count() >= 1, "element not rendered"
    return locator.first.evaluate("e => { const r = e.getBoundingClientRect(); return {x: r.x, y: r.y, width: r.width, height: r.height}; }")


def inside(b, width, height):
    return b["x"] >= 0 and b["y"] >= 0 and b["x"] + b["width"] <= width + 1 and b["y"] + b["height"] <= height + 1


def settled(cond, timeout=DEADLINE):
    """Wait up to ``timeout`` s for ``cond`` (the caller asserts it next, with its message)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end and not cond():
        time.sleep(0.1)


def plot(page, title):
    """The uPlot chart whose title starts with ``title``."""
    return page.locator(".uplot", has=page.get_by_text(title, exact=False))


def canvas_visible(page, width, height):
    """The 3D canvas is what lies at the middle of the gap between the two docked columns."""
    panels = page.evaluate("""() => {
        const c = document.querySelector('canvas'); const r = c.getBoundingClientRect();
        return {x: r.x, w: r.width, y: r.y, h: r.height};
    }""")
    assert panels["w"] > 300, "the 3D view is squeezed"
    x = panels["x"] + panels["w"] / 2
    y = panels["y"] + panels["h"] * 0.35
    return page.evaluate(f"document.elementFromPoint({x}, {y}).tagName") == "CANVAS"


@pytest.mark.parametrize("app_page", [(1280, 720)], indirect=True)
def test_lab_bench_at_1280x720_shows_slider_plots_and_metrics_at_once(app_page):
    """A classroom projector: the β1 slider, the metric row, the e plot and the σ plot are all in
    the viewport together, without scrolling or switching tabs, and the 3D arm is not covered."""
    app, page, session = app_page
    wait_for(lambda: "Tracking error" in page.inner_text("body"), what="the plots")
    time.sleep(1.0)
    parts = {
        "β1 slider": row(page, "β1"),
        "metric row": page.locator(".tsmc-metrics table"),
        "e plot": plot(page, "Tracking error"),
        "σ plot": plot(page, "Sliding variable"),
    }
    for name, locator in parts.items():  # the layout settles within seconds of the page's canvas reports
        settled(lambda: inside(box_of(page, locator), 1280, 720))
        assert inside(box_of(page, locator), 1280, 720), f"{name} is outside the 1280x720 viewport: {box_of(page, locator)}"
    metrics = page.locator(".tsmc-metrics").inner_text()
    for head in ("IAE", "t_e", "TV", "peak |τ|", "joint 2"):
        assert head in metrics
    assert canvas_visible(page, 1280, 720)
    shot(page, "lab_1280x720.png", settle=2.5)


@pytest.mark.parametrize("app_page", [(1920, 1080)], indirect=True)
def test_lab_bench_at_1920x1080_shows_every_plot_and_the_full_table(app_page):
    app, page, session = app_page
    wait_for(lambda: "All numbers: metrics" in page.inner_text("body"), timeout=DEADLINE, what="the second column")
    assert session.wait_checked(DEADLINE)
    time.sleep(1.5)
    titles = ("Tracking error", "Sliding variable", "Torque τ", "Joint angle q", "Phase portrait, joint 1", "Phase portrait, joint 2")
    for title in titles:
        settled(lambda: inside(box_of(page, plot(page, title)), 1920, 1080))
        assert inside(box_of(page, plot(page, title)), 1920, 1080), f"{title} is outside the 1920x1080 viewport"
    table = page.locator("table", has=page.get_by_text("2-norm", exact=False))
    assert inside(box_of(page, table), 1920, 1080), "the full table is outside the viewport"
    wait_for(lambda: "Accuracy check" in page.inner_text("body") and "Predicted" in page.inner_text("body"),
             what="the check and the predictions on the page")  # (the page may show them after the server has them)
    assert canvas_visible(page, 1920, 1080)
    shot(page, "lab_1920x1080.png", settle=2.5)


@pytest.mark.parametrize("app_page", [(1280, 720)], indirect=True)
def test_a_projector_at_1280x720_keeps_a_third_for_the_3d_view_and_whole_labels(app_page):
    """The projector size at 1280×720: the 3D view was 352 px (27 %) with the 3D panel over half of
    it and the arm's base, and dropdown texts were cut ("2-link planar (paper…"). Now the view
    keeps a third of the width, the 3D panel is minimized to its title bar (one click opens it)
    and every dropdown's every option fits its box."""
    app, page, session = app_page
    wait_for(lambda: "Tracking error" in page.inner_text("body"), what="the plots")
    page.get_by_role("button", name="projector").click()
    width = lambda: page.evaluate("() => document.querySelector('canvas').getBoundingClientRect().width")  # noqa: E731
    wait_for(lambda: width() >= 1280 / 3, what=f"a 3D view of a third of the window (it is {width():.0f} px)")
    wait_for(lambda: not page.get_by_text("Replay", exact=True).is_visible(), what="the 3D panel minimized")
    assert page.get_by_text("3D view", exact=True).first.is_visible()  # its title bar stays, and opens it:
    page.locator('[data-dock-bar="true"]', has=page.get_by_text("3D view", exact=True)).get_by_role("button", name="Expand panel").click()
    wait_for(lambda: page.get_by_text("Replay", exact=True).is_visible(), what="the 3D panel open again")
    session._projector("projector")  # the size sent again keeps what the user chose
    time.sleep(0.5)
    assert page.get_by_text("Replay", exact=True).is_visible()
    assert canvas_visible(page, 1280, 720)
    shot(page, "lab_1280x720_projector.png", settle=1.5)
    # Every option of every dropdown of the tab, drawn in a dropdown's font, fits the narrowest
    # text box of the controls and of the Tune tab (a select's scrollWidth cannot see the text run
    # under the chevron: "2-link planar (paper §4.1)" took 184 px of 179).
    page.get_by_text("Tune", exact=True).click()
    wait_for(lambda: page.get_by_text("Minimise", exact=True).is_visible(), what="the Tune tab")
    options = [(h.label, o) for h in session.gui._gui_input_handle_from_uuid.values()
               if isinstance(h, GuiDropdownHandle) for o in h.options]
    assert len(options) > 40 and any(label == "Robot" for label, _ in options)
    cut = page.evaluate("""(options) => {
        const boxes = [...document.querySelectorAll("input.mantine-Select-input")].filter(e => e.clientWidth > 0
            && e.getBoundingClientRect().right <= window.innerWidth);
        const room = Math.min(...boxes.map(e => { const st = getComputedStyle(e);
            return e.clientWidth - parseFloat(st.paddingLeft) - parseFloat(st.paddingRight); }));
        const pen = document.createElement("canvas").getContext("2d");
        pen.font = getComputedStyle(boxes[0]).font;
        return [boxes.length, room, options.filter(([l, o]) => pen.measureText(o).width > room)
                                          .map(([l, o]) => `${l}: ${o} (${Math.round(pen.measureText(o).width)} px)`)];
    }""", options)
    boxes, room, too_long = cut
    assert boxes >= 8 and room > 100, (boxes, room)
    assert not too_long, f"cut in a {room:.0f} px box: {too_long}"


def seen(page, label):
    """Whether the row of the control labelled ``label`` is on screen and not covered: the point
    at its middle belongs to it (a row scrolled out of its panel, or in a closed folder, fails)."""
    return page.evaluate("""(text) => {
        const walk = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT);
        for (let n; (n = walk.nextNode());) {
            if (n.nodeValue.trim() !== text) continue;
            const row = n.parentElement.closest(".mantine-Flex-root");
            if (!row || row.offsetParent === null) continue;
            const r = row.getBoundingClientRect();
            const x = r.left + r.width / 2, y = r.top + r.height / 2;
            if (r.height > 0 && y > 0 && y < window.innerHeight && row.contains(document.elementFromPoint(x, y))) return true;
        }
        return false;
    }""", label)


@pytest.mark.parametrize("app_page", [(1280, 720)], indirect=True)
def test_a_lesson_brings_the_controls_it_teaches_into_view_on_a_projector(app_page):
    """Issue 22: at 1280×720 in projector size, the β lesson's β1 slider was below the fold and the
    robustness lesson's u and noise sliders in a closed folder; a lesson now opens the folder,
    scrolls its first control to the middle of the panel and outlines them."""
    app, page, session = app_page
    wait_for(lambda: "Tracking error" in page.inner_text("body"), what="the plots")
    page.get_by_role("button", name="projector").click()
    assert session.controls.labels_of(("beta", "surface")) == ["β1", "β2", "β read as"]
    row = page.locator(".tsmc-metrics").filter(visible=True).first
    fits = lambda: row.evaluate("d => d.clientWidth > 200 && d.scrollWidth <= d.clientWidth + 1")  # noqa: E731
    for option, label, marks in (("3. β", "β1", "A above B"), ("6. Robustness", "Uncertainty u", "%"), ("5. ρ", "ρ (0 < ρ < 1)", "A above B")):
        choose(page, "Lesson", option)
        wait_for(lambda: page.locator(".tsmc-taught").count() >= 2, what=f"lesson {option}'s controls outlined")
        wait_for(lambda: seen(page, label), what=f"{label} in view for lesson {option}")
        # A above B (lessons 3, 5) or each value with its ▼▲ % (lesson 6) fit the 480 px column: side
        # by side they took 553 and 538 px
        wait_for(lambda: marks in row.inner_text(), what=f"lesson {option}'s metric row with '{marks}'")
        wait_for(fits, what=f"lesson {option}'s metric row within the results column")
    shot(page, "lesson_spotlight_1280x720.png", settle=0.5)


def test_the_page_opens_on_finite_time_and_the_papers_gains_are_one_click_away(app_page):
    app, page, session = app_page
    for text in ("Move a gain: the plots and the table on the right follow.", "Opening case", "settle in about 0.31 s"):
        wait_for(lambda: text in page.inner_text("body"), what=f"'{text}' on the page")  # (it may lag the server)
    assert all(m["t_e"] < 1.0 for m in session.result.metrics)
    page.get_by_text("Load the paper's own gains", exact=True).click()
    wait_for(lambda: session.result is not None and session.result.scenario.k2 == (5.0, 5.0), what="the paper's gains")
    try:
        wait_for(lambda: "do not converge within 10 s" in page.inner_text("body"), what="the sentence on why")
    except AssertionError as e:  # (failed once in ci-fresh after the paper's run came: say what each side had)
        shot(page, "FAILED_papers_gains_sentence.png", settle=0)
        raise AssertionError(f"{e}: the server's case line {session.controls.case_line.content!r}, k2 {session.result.scenario.k2}, "
                             f"sessions {len(app.sessions)}, the page: {page.inner_text('body')[:600]!r}") from None
    wait_for(lambda: "∞" in page.locator(".tsmc-metrics").inner_text(), what="t_e = ∞ in the metric row")


def test_the_plots_carry_markers_bands_and_axis_labels(app_page):
    app, page, session = app_page
    assert session.wait_checked(DEADLINE)
    legend = page.locator(".tsmc-legend").first.inner_text()
    for entry in ("joint 1", "t measured", "predicted", "±band", "±bound"):
        assert entry in legend
    axes = session.results.plots.handles["e"].axes  # uPlot draws the axis labels on its canvas
    assert axes[0]["label"] == "t (s)" and axes[1]["label"] == "e (rad)"
    assert "--" not in page.locator(".uplot").first.inner_text()  # no value placeholders in legends
    labels = session.results.plots.extra["e"]
    data = session.results.plots.handles["e"].data
    for name in ("t_e measured", "t_e predicted"):
        assert np.isfinite(data[1 + 2 + labels.index(name)]).sum() == 4  # a marker per joint
    page.get_by_text("log |e|, |σ|", exact=True).click()
    wait_for(lambda: "log scale" in plot(page, "Tracking error").inner_text(), what="the log scale")


def test_same_gains_on_every_joint_for_a_seven_joint_arm(app_page):
    app, page, session = app_page
    choose(page, "Robot", "Franka Panda")
    wait_for(lambda: session.result is not None and session.result.scenario.robot == "panda", timeout=DEADLINE, what="the Panda")
    wait_for(lambda: "β (every joint)" in page.inner_text("body"), what="one set of gains")
    assert "β7" not in page.inner_text("body")
    type_number(page, "k2 (every joint)", "120")
    wait_for(lambda: session.result is not None and session.result.scenario.k2 == (120.0,) * 7, what="k2 on all joints")
    page.get_by_text("Same gains on every joint", exact=True).click()
    wait_for(lambda: "k2 joint 7" in page.inner_text("body"), what="per-joint sliders")
    shot(page, "app_panda.png", settle=2.0)


def test_a_value_is_sent_when_committed_and_a_refused_one_runs_nothing(app_page):
    """Issue 31: "8", "0" and Enter in β1 (maximum 50) ran β1 = 8 under a box reading 80. The keys
    stay in the page until the value is committed: "80" + Enter runs nothing, says why and puts
    the box back to what ran; "2", ".", "5" + Enter runs 2.5; keys without a commit send nothing."""
    app, page, session = app_page
    shown = session.result.scenario
    started = session.scheduler.by_kind[("main", "started")]
    box = number_box(page, "β1")
    box.click()
    box.press("Control+a")
    type_key_by_key(page, "80")
    time.sleep(1.0)  # (waits for something that must not come: a run of 8 or 80)
    assert session.scheduler.by_kind[("main", "started")] == started and session.runs.wanted == shown
    box.press("Enter")
    wait_for(lambda: "not run: β1 is at most 50 (got 80)" in page.inner_text("body"), what="the refusal")
    wait_for(lambda: box.input_value() == "15", what="the box back to what ran")
    assert session.runs.wanted == shown and session.scheduler.by_kind[("main", "started")] == started
    box.click()
    box.press("Control+a")
    type_key_by_key(page, "2.5")
    box.press("Enter")
    wait_for(lambda: session.runs.idle() and session.result.scenario.beta == (2.5, 15.0), what="β1 = 2.5 run")
    assert box.input_value() == "2.5" and "not run" not in session.results.status.content
    assert session.scheduler.by_kind[("main", "started")] == started + 1  # one run: 2.5, nothing on the way
    shown = session.result.scenario
    type_number(page, "k1 joint 2", "-1")  # leaving the box by Tab commits too
    wait_for(lambda: "not run: k1 joint 2 is at least 0 (got -1)" in page.inner_text("body"), what="the second refusal")
    wait_for(lambda: number_box(page, "k1 joint 2").input_value() == "5", what="k1 joint 2 back to 5")
    assert session.runs.wanted == shown


def test_text_that_is_not_a_number_gives_the_box_its_value_back_and_says_so(app_page):
    """Issue 24: "abc" typed into a number box left it blank; issue 31: letters were dropped
    without a word. A letter is kept out of the box with a note that says so; a commit of text that
    is not a number ("-", an emptied box) puts the box's last value back, with a note."""
    app, page, session = app_page
    shown = session.result.scenario
    box = number_box(page, "k1 joint 1")
    box.click()
    box.press("Control+a")
    page.keyboard.type("abc", delay=50)
    wait_for(lambda: "“c”: a number box takes digits" in page.inner_text("body"), what="the note on letters")
    box.press("Enter")
    assert box.input_value() == "5"
    for text, leave in (("-", "Tab"), ("", "Tab")):
        box.click()
        box.press("Control+a")
        if text:
            page.keyboard.type(text, delay=50)
        else:
            box.press("Backspace")
        box.press(leave)
        wait_for(lambda: box.input_value() == "5", what=f"k1 joint 1 back to 5 after {text!r}")
        said = "“-” is not a number" if text == "-" else "not a number"
        wait_for(lambda: f"{said}: back to 5 (not run)" in page.inner_text("body"), what="the note")
    type_number(page, "k1 joint 1", "7")  # a valid value runs as before
    wait_for(lambda: session.runs.idle() and session.result.scenario.k1[0] == 7.0, what="k1 = 7 run")
    assert session.result.scenario.k1[1] == shown.k1[1]


def test_a_seed_with_a_fraction_is_refused_not_rounded(app_page):
    """Issue 24: the seed box (step 1) took no decimals: "1.5" typed key by key ran as seed 15
    (the "." key was dropped), pasted as 1. The box takes the fraction and the run is refused,
    saying the seed must be a whole number."""
    app, page, session = app_page
    page.get_by_text("Situation: uncertainty, noise, actuators").click()
    box = number_box(page, "Noise seed")
    wait_for(lambda: box.is_visible(), what="the seed box")
    box.click()
    box.press("Control+a")
    page.keyboard.type("1.5", delay=120)
    box.press("Enter")
    wait_for(lambda: "not run: seed: must be a whole number, got 1.5" in page.inner_text("body"), what="the refusal")
    wait_for(lambda: box.input_value() == "0", what="the box back to the seed that ran")
    assert session.runs.wanted.seed == 0  # nothing on the way ran (no "1", no 15)
    type_number(page, "Noise seed", "2")
    wait_for(lambda: session.runs.idle() and session.result.scenario.seed == 2, what="seed 2 run")
    assert box.input_value() == "2"


def test_typing_a_decimal_key_by_key_is_not_refused_half_way(app_page):
    """A teacher types ρ = 0.7 key by key: the "0" on the way (outside 0 < ρ < 1) is never sent
    (issue 24 had to refuse it and leave the box alone). A "0" left in the box is refused when the
    box is left, and the box shows the ρ that ran."""
    app, page, session = app_page
    box = number_box(page, "ρ (0 < ρ < 1)")
    box.click()
    box.press("Control+a")
    page.keyboard.type("0.7", delay=150)
    box.press("Enter")
    wait_for(lambda: session.result is not None and session.result.scenario.rho == 0.7, timeout=DEADLINE, what="ρ = 0.7 run")
    assert box.input_value() == "0.7"
    assert "not run" not in session.results.status.content
    box.click()
    box.press("Control+a")
    page.keyboard.type("0", delay=150)  # and stops there: nothing is sent
    time.sleep(1.0)  # (waits for something that must not come)
    assert "not run" not in session.results.status.content and box.input_value() == "0"
    box.press("Tab")
    wait_for(lambda: "not run: ρ" in page.inner_text("body"), timeout=DEADLINE, what="the refusal of ρ = 0")
    wait_for(lambda: box.input_value() == "0.7", what="the box back to the ρ that ran")
    assert session.runs.wanted.rho == 0.7


# issue 24: the server wrote the value on show back into a box 1.5 s after a key it refused ("1"
# on the way to γ = 1.75) unless another key had reached it by then. On a busy machine the page
# (software WebGL on 2 shared cores) handles the keys late: the write came between two keys, the
# page put the box back to its last valid text with the caret after the first digit, and the next
# keys landed in that text (γ 1.75 ran as 1.7522222, ρ 0.65 as 0.55). STALL makes the page that
# busy after the first key, so the write (if any) comes between two keys every time.
STALL = 1.6  # s the page's main thread is busy after the first key (longer than the old 1.5 s grace)
# two per box (a leading digit then a decimal, and a zero after the point): the page test takes
# ≈ 10 s a decimal on a busy 2-core machine, and four per box added nothing the two do not catch
DECIMALS = (("γ (1 < γ < 2)", "gamma", ("1.75", "1.05")),
            ("ρ (0 < ρ < 1)", "rho", ("0.65", "0.05")))


def type_key_by_key(page, text, stall=0.0, delay=0.12):
    """Type ``text`` one key every ``delay`` s; after the first key the page is busy ``stall`` s."""
    for i, key in enumerate(text):
        page.keyboard.press(key)
        if i == 0 and stall:
            page.evaluate(f"() => {{ const end = performance.now() + {1000 * stall}; while (performance.now() < end) {{}} }}")
        time.sleep(delay)


@pytest.mark.parametrize("stall", [0.0, STALL], ids=["idle page", "busy page"])
def test_decimals_typed_key_by_key_run_as_typed(app_page, stall):
    """Four decimals typed key by key (120 ms per key, then Enter) into γ and ρ: each runs as
    typed and its box keeps the typed text, whether the page handles the keys at once or late."""
    app, page, session = app_page
    for label, field, texts in DECIMALS:
        box = number_box(page, label)
        for text in texts:
            box.click()
            box.press("Control+a")
            type_key_by_key(page, text, stall)
            box.press("Enter")
            wait_for(lambda: box.input_value() != text or (session.runs.idle() and getattr(session.result.scenario, field) == float(text)),
                     what=f"{field} = {text} run, or the box rewritten")
            assert box.input_value() == text, f"typed {text}, the box shows {box.input_value()}"
            assert getattr(session.result.scenario, field) == float(text), f"typed {text}, ran {getattr(session.result.scenario, field)}"
    assert session.result.scenario.gamma == 1.05 and session.result.scenario.rho == 0.05
    assert "not run" not in session.results.status.content


def test_gamma_shows_the_digits_of_its_step(app_page):
    """The paper's γ = 11/9 showed as 1.2222222 (viser took the box's digits from the initial
    value): it shows as 1.22, and the run keeps 11/9 (the page sends nothing back for it)."""
    app, page, session = app_page
    wait_for(lambda: number_box(page, "γ (1 < γ < 2)").input_value() == "1.22", what="γ shown as 1.22")
    assert number_box(page, "ρ (0 < ρ < 1)").input_value() == "0.4"
    session.controls.k1[0].value = 6.0  # a run after the page has shown γ: still the paper's γ
    assert session.wait_idle(DEADLINE)
    assert session.controls.gamma.value == 11 / 9 and session.result.scenario.gamma == 11 / 9


def test_a_lesson_is_one_click(app_page):
    app, page, session = app_page
    page.get_by_text("next ▶", exact=True).click()
    wait_for(lambda: "Lesson 1 of 6" in page.inner_text("body"), what="the lesson's callout")
    wait_for(lambda: session.result_b is not None, timeout=DEADLINE, what="the lesson's case B")
    wait_for(lambda: "log scale" in plot(page, "Tracking error").inner_text(), what="the e plot on a log scale")
    shot(page, "app_lesson1.png", settle=2.0)


def test_closing_the_tab_releases_its_session(browser):
    from app.ui.server.app import App

    app = App(port=0)
    try:
        page = browser.new_page()
        page.goto(app.url)
        wait_for(lambda: len(app.sessions) == 1, what="a session")
        session = next(iter(app.sessions.values()))
        session.controls.duration.value = 20.0  # a run is going when the tab closes
        page.close()
        wait_for(lambda: not app.sessions, what="the session to be released")
        assert session._closed.is_set()
        wait_for(lambda: not session.playback.thread.is_alive(), timeout=DEADLINE, what="the animation thread to end")
        assert not app.scheduler.busy(session)
        other = browser.new_page()  # the server keeps serving
        other.goto(app.url)
        wait_for(lambda: len(app.sessions) == 1, what="a new session")
        assert next(iter(app.sessions.values())).wait_idle(DEADLINE)
        other.close()
    finally:
        app.stop()


def test_the_page_is_there_before_the_first_result(browser):
    """Issue "newcomer": the panel and the scene show at once, "simulating…" in place of results.
    Every worker is held busy by a job of another tab, so the tab's first run cannot finish: its
    page must be there all the same (an ordering, not a stopwatch: it holds on a busy machine)."""
    from app.core import opening_scenario
    from app.ui.jobs.scheduler import Job
    from app.ui.server.app import App

    app = App(port=0)
    gate = threading.Event()
    try:
        for _ in range(app.scheduler.workers):
            app.scheduler.submit(Job(object(), "main", opening_scenario("planar_rr"), on_done=lambda *_: None,
                                     run=lambda progress, cancel: gate.wait(DEADLINE)))
        page = browser.new_page(viewport={"width": 1280, "height": 720})
        page.goto(app.url)
        wait_for(lambda: "Move a gain" in page.inner_text("body"), what="the header")
        session = next(iter(app.sessions.values()))
        assert session.runs.result is None and not session.wait_idle(0.0)  # no result yet: the page did not wait for one
        wait_for(lambda: "simulating" in page.inner_text("body") or "queued" in page.inner_text("body"),
                 what="the status of a run that waits for a worker")
        gate.set()
        assert session.wait_idle(DEADLINE)  # and the first result follows once a worker is free
        page.close()
    finally:
        gate.set()
        app.stop()


def test_a_share_link_opens_the_prepared_case(browser):
    import dataclasses

    from app.core import paper_scenario
    from app.core.scenario.presets import encode
    from app.ui.web.links import share_link
    from app.ui.server.app import App

    case = dataclasses.replace(paper_scenario("puma560"), surface="inverse", k2=[7, 8, 9])
    app = App(port=0)
    try:
        page = browser.new_page(viewport={"width": 1500, "height": 950})
        page.goto(share_link(f"127.0.0.1:{app.port}", encode(case)))
        wait_for(lambda: len(app.sessions) == 1, what="a session")
        session = next(iter(app.sessions.values()))
        assert session.wait_idle(DEADLINE) and session.result.scenario == case
        wait_for(lambda: "β3" in page.inner_text("body"), what="the PUMA's sliders")
        assert number_box(page, "k2 joint 3").input_value() == "9"
        page.close()
    finally:
        app.stop()


def test_compare_mode_in_the_page(app_page):
    app, page, session = app_page
    page.get_by_text("Compare A with B", exact=True).click()
    choose(page, "B controller", "SMC, linear surface")
    wait_for(lambda: session.result_b is not None, what="case B")
    wait_for(lambda: page.locator(".tsmc-metrics .vs").count() >= 8, what="the A / B metric row (B under A)")
    shot(page, "app_compare.png", settle=2.0)
    title = page.get_by_text("Phase portrait, joint 1", exact=False)
    title.scroll_into_view_if_needed()
    legend = page.locator(".uplot", has=title).inner_text()
    assert "σ = 0 (A)" in legend and "s = 0 (B)" in legend  # the compare-mode phase portrait: each law's own surface


def test_an_example_robot_data_arm_loads_with_its_meshes(app_page):
    app, page, session = app_page
    choose(page, "Robot", "UR5")
    wait_for(lambda: session.result is not None and session.result.scenario.robot == "ur5", what="the UR5 run")
    wait_for(lambda: "Load this arm's preset" in page.inner_text("body"), what="the arm's preset button")
    shot(page, "app_ur5.png", settle=2.0)


def run_background_tab(page, session, tab, field, handle, value, button, done, timeout, what):
    """On 1 s runs: open ``tab``, type ``value`` into ``field`` (until ``handle`` has it), click
    ``button`` and wait for the text ``done``."""
    session.controls.duration.value = 1.0
    assert session.wait_idle(DEADLINE)
    page.get_by_text(tab, exact=True).click()
    type_number(page, field, str(value))
    wait_for(lambda: handle.value == value, what=f"{field} = {value}")
    page.get_by_text(button, exact=True).click()
    wait_for(lambda: done in page.inner_text("body"), timeout=timeout, what=what)


def test_gain_map_tab_runs_and_the_best_cell_loads(app_page):
    app, page, session = app_page
    gm_view = session.longjobs.gainmap
    run_background_tab(page, session, "Gain map", "Cells per axis", gm_view.size, 3, "Run gain map", "Best Σ IAE", 120, "the gain map")
    gm = gm_view.map
    assert gm is not None and gm.maps["iae"].shape == (3, 3)
    assert page.locator(".tsmc-heat table").count() == 3
    page.get_by_text("Load the best cell (lowest Σ IAE)", exact=True).click()
    i, j = gm.best("iae")
    wait_for(lambda: session.result is not None and session.result.scenario == gm.scenario(i, j), what="the best cell's run")
    shot(page, "app_gainmap.png", settle=0.5)


def test_robustness_tab_runs_a_study_through_dask(app_page):
    app, page, session = app_page
    run_background_tab(page, session, "Study", "Cases", session.longjobs.robust.count, 10, "Run study", "controllers done", 180, "the study")
    wait_for(lambda: "settled" in page.inner_text("body"), what="the study's table")
    assert app._dask is not None
    shot(page, "app_robustness.png", settle=0.5)


@pytest.mark.parametrize("app_page", [(1280, 720)], indirect=True)
def test_tune_tab_runs_a_small_tuning_and_its_gains_load(app_page):
    """Issue 20: tens of evaluations from the Tune tab, its plots drawn, "Load the tuned gains"."""
    app, page, session = app_page
    view = session.longjobs.tuner
    run_background_tab(page, session, "Tune", "Evaluations", view.budget, 20, "Run tuning", "evaluations × 4 cases", 300,
                       "the tuning")
    r = view.result
    assert r is not None and r.evaluations == 20 and r.feasible
    wait_for(lambda: plot(page, "Convergence").count() == 1 and plot(page, "Every evaluation").count() == 1,
             what="the convergence and population plots")
    assert page.locator(".tsmc-metrics table", has=page.get_by_text("Σ TV", exact=True)).locator("tr").count() == 1 + 4  # the check: a row per case
    page.get_by_text("Load the tuned gains (A)", exact=True).click()
    wait_for(lambda: session.result is not None and session.result.scenario == r.best, what="the tuned gains' run")
    shot(page, "app_tune.png", settle=0.5)
