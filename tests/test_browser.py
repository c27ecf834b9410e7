"""End-to-end in Debian's chromium (Playwright, no browser download). Screenshots go to
``test-output/`` at the top of the repository, for a person to look at."""
import pathlib
import shutil
import time

import pytest

pytestmark = pytest.mark.browser

OUT = pathlib.Path(__file__).resolve().parents[1] / "test-output"
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--no-first-run", "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
]


def wait_for(cond, timeout=30.0, what="condition"):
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
def app_page(browser):
    from app.ui.server import App

    app = App(port=0)
    page = browser.new_page(viewport={"width": 1500, "height": 950})
    page.goto(app.url)
    wait_for(lambda: "Connecting" not in page.inner_text("body"), what="the page to connect")
    wait_for(lambda: len(app.sessions) == 1, what="a session")
    session = next(iter(app.sessions.values()))
    assert session.wait_idle(30)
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


def test_page_loads_with_canvas_and_panel(app_page):
    app, page, session = app_page
    assert page.locator("canvas").count() >= 1
    body = page.inner_text("body")
    for text in ("Robot & controller", "Gains", "Uncertainty & noise", "Reset to paper", "Status:"):
        assert text in body
    shot(page, "app_tune.png", settle=1.5)
    page.get_by_text("Results", exact=True).click()
    wait_for(lambda: "IAE" in page.inner_text("body"), what="the metrics table")
    shot(page, "app_results.png")


def test_beta_number_box_updates_the_metrics_table(app_page):
    app, page, session = app_page
    page.get_by_text("Results", exact=True).click()
    wait_for(lambda: "Table I" in page.inner_text("body"), what="the paper rows")
    page.get_by_text("Tune", exact=True).click()
    type_number(page, "β1", "3")
    wait_for(lambda: session.result is not None and session.result.scenario.beta[0] == 3.0, what="a run with β1 = 3")
    iae = f"{session.result.metrics[0]['iae']:.4g}"
    page.get_by_text("Results", exact=True).click()
    wait_for(lambda: iae in page.inner_text("body") and "Table I" not in page.inner_text("body"), what="the new IAE")


def test_switching_to_the_puma_loads_its_preset(app_page):
    app, page, session = app_page
    choose(page, "Robot", "PUMA 560 joints 1–3 (paper §4.2)")
    wait_for(lambda: session.result is not None and session.result.scenario.robot == "puma560", what="the PUMA run")
    wait_for(lambda: "β3" in page.inner_text("body"), what="the third joint's sliders")
    assert number_box(page, "β1").input_value() == "21"
    shot(page, "app_puma.png", settle=1.5)


def test_closing_the_tab_releases_its_session(browser):
    from app.ui.server import App

    app = App(port=0)
    try:
        page = browser.new_page()
        page.goto(app.url)
        wait_for(lambda: len(app.sessions) == 1, what="a session")
        session = next(iter(app.sessions.values()))
        session.panel.duration.value = 20.0  # a run is going when the tab closes
        page.close()
        wait_for(lambda: not app.sessions, what="the session to be released")
        assert session._closed.is_set()
        wait_for(lambda: not session._animator.is_alive(), timeout=10, what="the animation thread to end")
        assert not app.scheduler.busy(session)
        other = browser.new_page()  # the server keeps serving
        other.goto(app.url)
        wait_for(lambda: len(app.sessions) == 1, what="a new session")
        assert next(iter(app.sessions.values())).wait_idle(30)
        other.close()
    finally:
        app.stop()


def test_a_share_link_opens_the_prepared_case(browser):
    import dataclasses

    from app.core import paper_scenario
    from app.core.presets import encode
    from app.ui.links import share_link
    from app.ui.server import App

    case = dataclasses.replace(paper_scenario("puma560"), surface="inverse", k2=[7, 8, 9])
    app = App(port=0)
    try:
        page = browser.new_page(viewport={"width": 1500, "height": 950})
        page.goto(share_link(f"127.0.0.1:{app.port}", encode(case)))
        wait_for(lambda: len(app.sessions) == 1, what="a session")
        session = next(iter(app.sessions.values()))
        assert session.wait_idle(30) and session.result.scenario == case
        wait_for(lambda: "β3" in page.inner_text("body"), what="the PUMA's sliders")
        assert number_box(page, "k2 joint 3").input_value() == "9"
        page.close()
    finally:
        app.stop()


def test_compare_mode_in_the_page(app_page):
    app, page, session = app_page
    page.get_by_text("Compare A vs B", exact=True).click()
    choose(page, "B controller", "conventional SMC (linear surface)")
    wait_for(lambda: session.result_b is not None, what="case B")
    page.get_by_text("Results", exact=True).click()
    wait_for(lambda: "Better values: A" in page.inner_text("body"), what="the A/B table")
    assert "B: smc" in page.inner_text("body")
    shot(page, "app_compare.png")
    title = page.get_by_text("Phase portrait joint 1", exact=False)
    title.scroll_into_view_if_needed()
    legend = page.locator(".uplot", has=title).inner_text()
    assert "σ = 0 (A)" in legend and "σ = 0 (B)" in legend  # the compare-mode phase portrait
    shot(page, "app_compare_phase.png")


def test_an_example_robot_data_arm_loads_with_its_meshes(app_page):
    app, page, session = app_page
    choose(page, "Robot", "UR5 (example-robot-data)")
    wait_for(lambda: session.result is not None and session.result.scenario.robot == "ur5", what="the UR5 run")
    wait_for(lambda: "β6" in page.inner_text("body") and "Reset to preset" in page.inner_text("body"), what="six joints")
    shot(page, "app_ur5.png", settle=2.0)


def run_background_tab(page, session, tab, field, handle, value, button, done, timeout, what):
    """On 1 s runs: open ``tab``, type ``value`` into ``field`` (until ``handle`` has it), click
    ``button`` and wait for the text ``done``."""
    session.panel.duration.value = 1.0
    assert session.wait_idle(30)
    page.get_by_text(tab, exact=True).click()
    type_number(page, field, str(value))
    wait_for(lambda: handle.value == value, what=f"{field} = {value}")
    page.get_by_text(button, exact=True).click()
    wait_for(lambda: done in page.inner_text("body"), timeout=timeout, what=what)


def test_gain_map_tab_runs_and_a_tile_click_loads_gains(app_page):
    app, page, session = app_page
    run_background_tab(page, session, "Gain map", "Cells per axis", session.gainmap.size, 3, "Run gain map", "Best Σ IAE", 120, "the gain map")
    gm = session.gainmap.map
    assert gm is not None and gm.maps["iae"].shape == (3, 3)
    page.get_by_text("Load the best cell (lowest Σ IAE)", exact=True).click()
    i, j = gm.best("iae")
    wait_for(lambda: session.result is not None and session.result.scenario == gm.scenario(i, j), what="the best cell's run")
    shot(page, "app_gainmap.png", settle=0.0)


def test_robustness_tab_runs_a_study_through_dask(app_page):
    app, page, session = app_page
    run_background_tab(page, session, "Robustness", "Cases", session.robust.count, 10, "Run study", "controllers done", 180, "the study")
    assert "settled" in page.inner_text("body") and app._dask is not None
    shot(page, "app_robustness.png", settle=0.0)
