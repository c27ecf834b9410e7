"""What a student sees while the page loads on a busy laptop (issue 31): Chromium beside two busy
processes per core, the app as ``python -m app`` in its own process, the page sampled every second
from inside it (its own clock, so a sample is what the page showed at that moment) for 40 s after it
connected, and on until it has 10 samples after the first 5 s (a starved page samples less often). After the first 5 s no sample may show a plot narrower than 250 px, the 3D view
uncovered on less than a fifth of the screen, or, at 1280 px, two results columns (the layouts the
old canvas-report negotiation passed through for 20–50 s). The screenshots at 3 s and 10 s go to
test-output/ for a person to look at."""
import os
import subprocess
import sys
import time

import pytest
from deadlines import DEADLINE
from serving import start_app
from test_browser import OUT, browser, wait_for  # noqa: F401,F811  (the module's Chromium)

pytestmark = [pytest.mark.browser, pytest.mark.slow]

SECONDS = 40.0
GRACE = 5.0  # s after connect before a sample counts
MIN_PLOT = 250  # px
MIN_SAMPLES = 10  # after GRACE: fewer cannot tell a layout that settles from one that flickers
MIN_VIEW = 0.2  # of the screen: the 3D canvas is what a point of a 32 × 18 grid hits
# In the page, every second from its first frame: the time since the page first showed its status
# line (connected and built), the widths of the plots on screen, the share of grid points on the
# 3D canvas, and the docked columns on the right (tab groups at distinct x).
SAMPLER = """
window.__tsmcSamples = []; let t0 = null;
setInterval(() => {
  const now = performance.now();
  if (t0 === null) { if (document.body && document.body.innerText.includes("Status:")) t0 = now; else return; }
  const W = innerWidth, H = innerHeight; let hits = 0;
  for (let i = 0; i < 32; i++) for (let j = 0; j < 18; j++) {
    const e = document.elementFromPoint((i + 0.5) * W / 32, (j + 0.5) * H / 18);
    if (e && e.tagName === "CANVAS" && !e.closest(".uplot")) hits++; }
  const plots = [...document.querySelectorAll(".uplot")].filter(u => getComputedStyle(u).visibility !== "hidden").map(u => {
      const r = u.getBoundingClientRect(), t = u.querySelector(".u-title");
      return {w: Math.round(r.width), h: Math.round(r.height), x: r.x, y: r.y, title: t ? t.textContent : ""}; })
    .filter(p => p.w > 0 && p.h > 0 && p.x < W && p.y < H && p.x + p.w > 0 && p.y + p.h > 0);
  const xs = new Set([...document.querySelectorAll('[data-dock-region="right"] [data-dock-group]')]
    .filter(g => g.getBoundingClientRect().width > 0).map(g => Math.round(g.getBoundingClientRect().x)));
  window.__tsmcSamples.push({t: (now - t0) / 1000, view: hits / (32 * 18), plots, columns: xs.size});
}, 1000);
"""


def bad_samples(samples: list[dict], width: int) -> list[str]:
    """What is wrong with each sample after :data:`GRACE` s (one line each)."""
    out = []
    for s in samples:
        if s["t"] < GRACE:
            continue
        wrong = [f"a {p['w']} px plot ({p['title'][:30]})" for p in s["plots"] if p["w"] < MIN_PLOT]
        if s["view"] < MIN_VIEW:
            wrong.append(f"the 3D view uncovered on {100 * s['view']:.0f} % of the screen")
        if width < 1800 and s["columns"] > 1:
            wrong.append(f"{s['columns']} results columns")
        if wrong:
            out.append(f"t = {s['t']:.1f} s: " + ", ".join(wrong))
    return out


@pytest.mark.parametrize("size", [(1280, 720), (1920, 1080)], ids=["1280x720", "1920x1080"])
def test_the_page_shows_its_layout_at_once_on_a_busy_machine(browser, size):  # noqa: F811
    width, height = size
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2 * (os.cpu_count() or 1))]
    served = None
    page = None
    try:
        served = start_app()
        page = browser.new_page(viewport={"width": width, "height": height})
        page.add_init_script(SAMPLER)
        page.goto(f"http://127.0.0.1:{served.port}/")
        shots: set[int] = set()

        def enough() -> bool:
            # A light question (two numbers, once a second: each evaluate takes the page's main
            # thread, which the busy machine already starves); the page's own clock says when.
            n, t = page.evaluate(
                "(() => { const s = window.__tsmcSamples || []; "
                f"return [s.filter(x => x.t >= {GRACE}).length, s.length ? s[s.length - 1].t : 0]; }})()")
            for mark in (3, 10):
                if t >= mark and mark not in shots:
                    OUT.mkdir(exist_ok=True)
                    page.screenshot(path=str(OUT / f"under_load_{width}x{height}_{mark}s.png"))
                    shots.add(mark)
            time.sleep(1.0)
            # 40 s of the page's time, and enough samples in them to tell (a starved page samples
            # less often than once a second: it then samples on until it has MIN_SAMPLES)
            return t >= SECONDS and n >= MIN_SAMPLES

        wait_for(enough, timeout=4 * DEADLINE, what=f"{SECONDS:g} s and {MIN_SAMPLES} samples after the page connected")
        samples = page.evaluate("window.__tsmcSamples")
    finally:
        for p in busy:
            p.kill()
            p.wait()
        if page is not None:
            page.close()
        if served is not None:
            served.stop()
    counted = [s for s in samples if s["t"] >= GRACE]
    assert len(counted) >= MIN_SAMPLES, f"the page sampled itself {len(counted)} times after {GRACE:g} s (too busy to tell)"
    bad = bad_samples(samples, width)
    assert not bad, f"{len(bad)} of {len(counted)} samples after {GRACE:g} s show a broken layout:\n" + "\n".join(bad[:20])
    if width >= 1800:  # the wide layout has its second column once the page has drawn it
        assert max(s["columns"] for s in counted) == 2
    assert all(s["plots"] for s in counted[-5:]), "no plot on screen at the end"


def test_a_broken_sample_is_named():
    """The checker itself (without a browser): each broken kind is reported, the grace time ignored."""
    ok = {"t": 6.0, "view": 0.3, "plots": [{"w": 450, "title": "e"}], "columns": 1}
    assert bad_samples([ok], 1280) == []
    assert bad_samples([{**ok, "t": 1.0, "view": 0.0}], 1280) == []
    assert "a 56 px plot" in bad_samples([{**ok, "plots": [{"w": 56, "title": "Tracking error"}]}], 1280)[0]
    assert "uncovered on 15 %" in bad_samples([{**ok, "view": 0.15}], 1280)[0]
    assert "2 results columns" in bad_samples([{**ok, "columns": 2}], 1280)[0]
    assert bad_samples([{**ok, "columns": 2}], 1920) == []
