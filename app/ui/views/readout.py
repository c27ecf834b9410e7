"""The cursor readout of every plot: at the pointer, t and each run's value per joint, and A − B
in compare mode; on a phase portrait, the pointer's (e, ė) (issue 34: "it lets me point at numbers
on the projector").

viser's uPlot component keeps each chart in ``window.__viserTestpoints.uplots`` (it registers every
chart it makes, for its own tests); :data:`READOUT_SCRIPT` finds the chart under the pointer there
and, after uPlot has moved its cursor (the listener runs as the event bubbles up to the document),
writes a box beside the pointer: the x value of the cursor's sample and each signal's value there
(the signals are the series named like ``e1``, ``σ2 A``, ``τ1 B``, ``q_d1``, ``ė``: the markers,
bands and bounds are left out), and for each pair "X A" / "X B" their difference. On a log plot
(its curves are log₁₀|x|) it says |x| itself and, for a pair, |A| / |B|. A phase
portrait's x (e) is not sorted, so there it says where the pointer is, in the plot's units. The
box's text takes the page's root size (a projector's 22 px). It runs as an inline event handler
(:func:`app.ui.views.boxes.run_in_page`), under the page's Content-Security-Policy.
"""
from __future__ import annotations

from .boxes import run_in_page

READOUT_SCRIPT = r"""
if (!window.tsmcReadout) {
  window.tsmcReadout = true;
  const box = document.createElement("div");
  box.className = "tsmc-readout";
  box.style.display = "none";
  document.body.appendChild(box);
  const signal = /^(e|σ|s|τ|q|q_d|ė)\d*( A| B)?$/;
  const fmt = (x) => (x === null || x === undefined || !Number.isFinite(x)) ? "–" : Math.abs(x) >= 1e4 || (Math.abs(x) < 1e-3 && x !== 0) ? x.toExponential(3) : x.toPrecision(4);
  const charts = () => Object.values((window.__viserTestpoints || {}).uplots || {}).map((x) => x.chart);
  const hide = () => { box.style.display = "none"; };
  const lines = (chart, e) => {
    const xLabel = chart.series[0].label || "x";
    if (/^e \(rad\)/.test(xLabel)) {  /* a phase portrait: where the pointer is */
      const r = chart.over.getBoundingClientRect();
      const x = chart.posToVal(e.clientX - r.left, "x"), y = chart.posToVal(e.clientY - r.top, "y");
      return ["pointer: e = " + fmt(x) + " rad, ė = " + fmt(y) + " rad/s"];
    }
    const i = chart.cursor.idx;
    if (i === null || i === undefined) return null;
    const out = [xLabel.replace(" (s)", "") + " = " + fmt(chart.data[0][i]) + " s"];
    /* a log plot draws log₁₀|x|: the readout says |x| itself, and B's size against A's as a ratio */
    const logged = /^log₁₀/.test((chart.axes[1] || {}).label || "");
    const named = {};
    chart.series.forEach((s, k) => {
      if (k === 0 || !signal.test(s.label || "")) return;
      const v = chart.data[k][i];
      named[s.label] = logged && v !== null && v !== undefined ? Math.pow(10, v) : v;
      out.push(logged ? "|" + s.label + "| = " + fmt(named[s.label]) : s.label + " = " + fmt(v));
    });
    for (const label of Object.keys(named)) {
      if (!label.endsWith(" A")) continue;
      const base = label.slice(0, -2), b = named[base + " B"];
      if (b === undefined) continue;
      out.push(logged ? "|" + base + " A| / |" + base + " B| = " + fmt(named[label] / b) : base + " A − B = " + fmt(named[label] - b));
    }
    return out;
  };
  document.addEventListener("mousemove", (e) => {
    const over = e.target && e.target.closest ? e.target.closest(".u-over") : null;
    if (!over) { hide(); return; }
    const chart = charts().find((c) => c.over === over);
    const text = chart ? lines(chart, e) : null;
    if (!text) { hide(); return; }
    box.textContent = text.join("\n");
    box.style.display = "block";
    const w = box.offsetWidth, h = box.offsetHeight;
    box.style.left = Math.max(4, e.clientX + 16 + w > innerWidth ? e.clientX - 16 - w : e.clientX + 16) + "px";
    box.style.top = Math.max(4, Math.min(innerHeight - h - 4, e.clientY + 16)) + "px";
  });
  document.addEventListener("mouseleave", hide);
}
"""
READOUT_STYLE = (".tsmc-readout { position: fixed; z-index: 1001; pointer-events: none; white-space: pre; "
                 "font: 0.8rem/1.35 ui-monospace, monospace; background: rgba(255, 255, 255, 0.95); color: #222; "
                 "border: 1px solid #999; border-radius: 4px; padding: 0.25em 0.5em; box-shadow: 0 1px 4px rgba(0,0,0,0.15); }")


def readout_script() -> str:
    """The HTML that runs :data:`READOUT_SCRIPT` once in the page (its box's style is in the page's
    stylesheet, :func:`app.ui.views.style.page_stylesheet`)."""
    return run_in_page(READOUT_SCRIPT)
