"""The controls a lesson is about, brought into view and outlined for a few seconds.

A lesson that teaches β must not leave β below the fold of a projector's 720 px, nor in a folder
that is closed (the uncertainty and noise sliders of the robustness lesson are in the collapsed
"Situation" folder). viser has no call to scroll its panel or to open a folder, so the page does
it: :func:`spotlight_html` is an HTML element that runs :data:`SPOTLIGHT_SCRIPT` once per new
content (:func:`app.ui.views.boxes.run_in_page`, as the number boxes' script, under the same
Content-Security-Policy). The script finds each control's row by its label, opens the closed
folders around the first one (a click on the folder's title, as a user would), scrolls the
panel so that it is in the middle, and outlines every row for :data:`OUTLINE_MS`. It also brings
the lesson's first plot (its title marked "▶") into view in the results column, and hides the
controls' tooltips while the outline lasts (the tooltip of the control left under the mouse by the
scroll covered the outlined rows, issue 31).

The rows are found by their label text, so the server names them by the handles' labels
(:meth:`app.ui.tab.controls.Controls.labels_of`). A label that is not on the page (a hidden control)
is skipped; the script retries for about 3 s while the panel catches up with the lesson's case.
"""
from __future__ import annotations

import json

from ..views.boxes import run_in_page

OUTLINE_MS = 5000
SPOTLIGHT_SCRIPT = r"""
(function (img) {
  const labels = JSON.parse(img.dataset.labels), outline = Number(img.dataset.ms);
  const rowOf = (text) => {
    const walk = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT);
    for (let n; (n = walk.nextNode());) {
      if (n.nodeValue.trim() !== text) continue;
      const row = n.parentElement.closest(".mantine-Flex-root");
      if (row) return row;
    }
    return null;
  };
  const closedFolder = (row) => {
    /* the outermost hidden ancestor whose parent shows: a folder's body if the parent's first
       child (the folder's title bar) is another element */
    let hidden = null;
    for (let e = row; e && e !== document.body; e = e.parentElement) {
      if (e.offsetParent === null && e.parentElement && e.parentElement.offsetParent !== null) hidden = e;
    }
    if (!hidden) return null;
    const head = hidden.parentElement.firstElementChild;
    return head && head !== hidden ? head : null;
  };
  const scroller = (e) => {  /* the nearest ancestor that scrolls up and down */
    for (let p = e.parentElement; p && p !== document.body; p = p.parentElement) {
      const y = getComputedStyle(p).overflowY;
      if ((y === "auto" || y === "scroll") && p.scrollHeight > p.clientHeight) return p;
    }
    return null;
  };
  const bring = (e, where) => {  /* up or down only: scrollIntoView also scrolled the columns sideways */
    const box = scroller(e);
    if (!box) return;
    const r = e.getBoundingClientRect(), b = box.getBoundingClientRect();
    box.scrollTop += where === "center" ? (r.top + r.height / 2) - (b.top + b.height / 2) : Math.max(0, r.bottom - b.bottom);
  };
  let tries = 0;
  const go = () => {
    const rows = labels.map(rowOf).filter((r) => r);
    const first = rows[0];
    if (!first) { if (++tries < 20) setTimeout(go, 150); return; }
    if (first.offsetParent === null) {
      const head = closedFolder(first);
      if (head && tries < 20) { tries++; head.click(); setTimeout(go, 350); return; }
      if (++tries < 20) setTimeout(go, 150);
      return;
    }
    bring(first, "center");
    document.body.classList.add("tsmc-spotlight");
    for (const r of rows) r.classList.add("tsmc-taught");
    setTimeout(() => {
      for (const r of rows) r.classList.remove("tsmc-taught");
      document.body.classList.remove("tsmc-spotlight");
    }, outline);
    const plot = [...document.querySelectorAll(".uplot .u-title")].find((t) => t.textContent.startsWith("\u25b6"));
    if (plot) bring(plot.closest(".uplot"), "end");
  };
  setTimeout(go, 100);
})(this);
"""
STYLE = (".tsmc-taught { outline: 3px solid #e8590c; outline-offset: 1px; border-radius: 4px; "
         "background: #fff4e6; } body.tsmc-spotlight .mantine-Tooltip-tooltip { display: none !important; }")


def spotlight_html(labels: list[str], nonce: int) -> str:
    """The element that brings the rows labelled ``labels`` into view (the first one centred);
    ``nonce`` makes each call new content, so that the page runs the script again."""
    if not labels:
        return ""
    return f"<style>{STYLE}</style>" + run_in_page(SPOTLIGHT_SCRIPT, n=str(nonce), ms=str(OUTLINE_MS), labels=json.dumps(labels))


TAB_SCRIPT = r"""
(function (img) {
  let tries = 0;
  const go = () => {
    const tab = [...document.querySelectorAll('[data-dock-region="right"] [role="tab"]')].find((t) => t.textContent.trim() === img.dataset.tab);
    if (tab) {
      if (tab.getAttribute("aria-selected") !== "true") {  /* the dock's tabs answer a press and release, as a hand's */
        const r = tab.getBoundingClientRect(), at = { bubbles: true, cancelable: true, pointerId: 1, isPrimary: true,
          pointerType: "mouse", button: 0, buttons: 1, clientX: r.x + r.width / 2, clientY: r.y + r.height / 2 };
        tab.dispatchEvent(new PointerEvent("pointerdown", at));
        tab.dispatchEvent(new PointerEvent("pointerup", { ...at, buttons: 0 }));
        tab.dispatchEvent(new MouseEvent("click", { ...at, buttons: 0 }));
      }
      return;
    }
    if (++tries < 20) setTimeout(go, 150);
  };
  go();
})(this);
"""


def open_tab_html(name: str, nonce: int) -> str:
    """The element that opens the results column's tab ``name`` (a click on it, as a user would:
    viser has no call to choose a panel's tab); ``nonce``: new content each time."""
    return run_in_page(TAB_SCRIPT, n=str(nonce), tab=name)
