"""The controls a lesson is about, brought into view and outlined for a few seconds.

A lesson that teaches β must not leave β below the fold of a projector's 720 px, nor in a folder
that is closed (the uncertainty and noise sliders of the robustness lesson are in the collapsed
"Situation" folder). viser has no call to scroll its panel or to open a folder, so the page does
it: :func:`spotlight_html` is an HTML element that runs :data:`SPOTLIGHT_SCRIPT` once per new
content (:func:`app.ui.boxes.run_in_page`, as the number boxes' script, under the same
Content-Security-Policy). The script finds each control's row by its label, opens the closed
folders around the first one (a click on the folder's title, as a user would), scrolls the
panel so that it is in the middle, and outlines every row for :data:`OUTLINE_MS`.

The rows are found by their label text, so the server names them by the handles' labels
(:meth:`app.ui.controls.Controls.labels_of`). A label that is not on the page (a hidden control)
is skipped; the script retries for about 3 s while the panel catches up with the lesson's case.
"""
from __future__ import annotations

import json

from .boxes import run_in_page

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
    first.scrollIntoView({ block: "center", behavior: "instant" });
    for (const r of rows) r.classList.add("tsmc-taught");
    setTimeout(() => { for (const r of rows) r.classList.remove("tsmc-taught"); }, outline);
  };
  setTimeout(go, 100);
})(this);
"""
STYLE = (".tsmc-taught { outline: 3px solid #e8590c; outline-offset: 1px; border-radius: 4px; "
         "background: #fff4e6; }")


def spotlight_html(labels: list[str], nonce: int) -> str:
    """The element that brings the rows labelled ``labels`` into view (the first one centred);
    ``nonce`` makes each call new content, so that the page runs the script again."""
    if not labels:
        return ""
    return f"<style>{STYLE}</style>" + run_in_page(SPOTLIGHT_SCRIPT, n=str(nonce), ms=str(OUTLINE_MS), labels=json.dumps(labels))
