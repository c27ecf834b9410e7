"""The page's look: a stylesheet for the panels (normal and *projector* sizes) and the colours
every view shares.

viser renders a GUI HTML element as raw HTML, so a ``<style>`` element placed in the panel
restyles the whole page; :func:`stylesheet` is that element's content. The projector size makes
panel text ≥ 16 px (Mantine sizes its text in rem, so the root font size scales it all); uPlot
draws on a canvas, so :func:`plot_font` gives its axis fonts separately.
"""
from __future__ import annotations

import html

COLORS = ("#e4572e", "#2e86ab", "#3bb273", "#7768ae", "#f0a202", "#17becf", "#8c564b")  # per joint
MARK = "#555"  # measured times (t_σ, t_e)
PREDICTED = "#b07aa1"  # predicted times and bounds
BAND = "#999"  # the ±band of t_σ, t_e
HIGHLIGHT = "#f0a202"  # what a lesson points at

# per size: the root font size (px), the width (px) of a results column and of the controls
# column. Projector: 360 + 480 px leave a 1280 px window's 3D view 440 px, a third of it.
SIZES = {"normal": (17, 470, 360), "projector": (22, 480, 360)}
# viser gives every control's label a column 6.6125em wide; on a projector that leaves a dropdown
# too little room for its text ("2-link planar (paper…"): the labels get 4.8em and wrap instead
LABEL_COLUMN = '[style*="width: 6.6125em"]'



HEAD_SCRIPT = r"""
(function (img) {
  let s = document.getElementById("tsmc-stylesheet");
  if (!s) { s = document.createElement("style"); s.id = "tsmc-stylesheet"; document.head.appendChild(s); }
  if (s.textContent !== img.dataset.css) s.textContent = img.dataset.css;
})(this);
"""


def page_stylesheet(size: str = "normal") -> str:
    """The HTML that puts :func:`stylesheet` into the page's ``<head>`` (its own ``<style>``
    element there, replaced at each call): the element that carries it sits in the controls
    column, which presenter mode folds away, and a folded panel's content leaves the page — its
    ``<style>`` with it (issue 34: the metric row lost its styles)."""
    from .boxes import NOTE_STYLE, run_in_page  # (boxes and readout import nothing of this module's)
    from .readout import READOUT_STYLE

    css = stylesheet(size)
    return run_in_page(HEAD_SCRIPT, css=css[len("<style>"):-len("</style>")] + NOTE_STYLE + READOUT_STYLE)


def stylesheet(size: str = "normal") -> str:
    """A ``<style>`` element for ``size`` ("normal" or "projector")."""
    root = SIZES[size][0]
    labels = f"{LABEL_COLUMN} {{ width: 4.8em !important; }}" if size == "projector" else ""
    if size == "projector":  # a value and its ▼▲ side by side take 538 px of the 480: one under the other
        labels += "\n.tsmc-metrics .delta-good, .tsmc-metrics .delta-bad { display: block; }"
    return f"""<style>
html {{ font-size: {root}px; }}
{labels}
.tsmc-metrics, .tsmc-live {{ padding-right: 0.7em; }}
.tsmc-metrics table, .tsmc-live table {{ border-collapse: collapse; width: 100%; font-variant-numeric: tabular-nums; font-size: 0.92em; }}
.tsmc-metrics th, .tsmc-metrics td, .tsmc-live th, .tsmc-live td {{ padding: 0.12em 0.3em; text-align: right; white-space: nowrap; }}
.tsmc-metrics th, .tsmc-live th {{ font-weight: 600; border-bottom: 1px solid #ccc; }}
.tsmc-metrics td:first-child, .tsmc-metrics th:first-child, .tsmc-live td:first-child, .tsmc-live th:first-child {{ text-align: left; }}
.tsmc-metrics .hl {{ background: {HIGHLIGHT}33; outline: 2px solid {HIGHLIGHT}; }}
.tsmc-metrics .flag {{ color: #b35900; }}
.tsmc-metrics .bad {{ color: #b00020; }}
.tsmc-metrics tr.bad td {{ font-weight: 600; }}
.tsmc-metrics .delta-good {{ color: #1b7f3b; font-size: 0.8em; }}
.tsmc-metrics .vs {{ display: block; color: #555; }}  /* B under A: side by side the row was cut at 1280 px (issue 31) */
.tsmc-metrics .delta-bad {{ color: #b00020; font-size: 0.8em; }}
.tsmc-note {{ font-size: 0.85em; color: #555; line-height: 1.3; }}
.tsmc-sent {{ font-size: 0.9em; background: #eef5ff; border-left: 3px solid #1c7ed6; padding: 0.2em 0.5em; margin-bottom: 0.2em; }}
.tsmc-alert {{ font-size: 0.85em; color: #8a1c1c; background: #fff5f5; border-left: 3px solid #c92a2a; padding: 0.2em 0.5em; margin-bottom: 0.2em; overflow-wrap: anywhere; }}
.tsmc-lesson {{ border-left: 4px solid {HIGHLIGHT}; background: {HIGHLIGHT}1a; padding: 0.4em 0.6em; }}
.tsmc-header b {{ font-size: 1.05em; }}
.tsmc-legend span {{ white-space: nowrap; margin-right: 0.7em; }}
.uplot .u-legend {{ margin: 0 !important; }}  /* viser pulls a plot's legend up over its x axis label */
.tsmc-heat table {{ border-collapse: collapse; font-size: 0.72em; }}
.tsmc-heat td {{ width: 1.7em; height: 1.25em; padding: 0; text-align: center; }}
.tsmc-heat td.cur {{ outline: 2px solid #000; outline-offset: -2px; }}
.tsmc-heat td.best {{ font-weight: 700; }}
.tsmc-heat th {{ font-weight: 400; padding: 0 0.25em; white-space: nowrap; }}
</style>"""


def plot_font(size: str = "normal") -> tuple[str, str, float]:
    """(tick font, label font, line width) of the uPlot charts for ``size``."""
    if size == "projector":
        return "16px sans-serif", "bold 17px sans-serif", 2.5
    return "12px sans-serif", "bold 13px sans-serif", 1.6


def swatch(color: str, dashed: bool = False, text: str = "", tip: str = "") -> str:
    """An inline legend entry: a short line in ``color`` (dashed or solid) and ``text`` (``tip``:
    its tooltip, the longer meaning)."""
    style = "dashed" if dashed else "solid"
    title = f' title="{html.escape(tip, quote=True)}"' if tip else ""
    return (f'<span{title}><span style="display:inline-block;width:1.6em;border-top:3px {style} {color};'
            f'vertical-align:middle"></span> {text}</span>')
