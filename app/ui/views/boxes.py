"""Number boxes: a value is sent when it is committed, text that is not a number says so, and
boxes for whole numbers.

viser's number boxes (a slider's box, ``add_number``) send their value at every key: typing "80"
into β1 ran β1 = 8 first, and the box read 80 over the β1 = 8 run while the refusal of 80 came
later, if at all (issue 31). :data:`BOX_SCRIPT`, a few lines of script for the page carried by an
HTML element (:func:`box_script`), keeps a number box's keys in the page: the box shows what is
typed, and its text is handed on (and so sent) only when it is **committed** — Enter, or the box
losing the focus. The page's own clamp to the slider's range on leaving a box is kept out of it
too, so the server hears what was typed and refuses a value outside the range, saying so, and
puts the box back to the value in force (:mod:`app.ui.tab.edits`). A commit of text that is not a
number ("abc", "-", an emptied box) sends nothing: the box shows its last committed text again and
a note says why ("“-” is not a number: back to 5 (not run)"), as does a key that a number box
drops ("“a”: a number box takes digits, “.”, “-” and “e”"), for 8 s at the bottom left of the
page. The script runs as an inline event handler (as does :mod:`app.ui.tab.spotlight`'s), which
the page's Content-Security-Policy allows for viser's own inline loader (``'unsafe-inline'``, no
``eval``). The arrow keys still step a box at once (a step is a commit), and a slider's track
sends its value as it is dragged (the plots follow the hand).

A box of step 1 takes no decimals (viser's precision follows the step) and the page dropped the
"." key: a seed typed as 1.5 ran as 15 (or, pasted, as 1). :func:`add_whole` makes a box that
takes decimals, so that 1.5 reaches the server and :func:`whole` refuses it, saying so.
"""
from __future__ import annotations

import html
import math
from typing import Any

BOX_SCRIPT = r"""
if (!window.tsmcBoxes) {
  window.tsmcBoxes = true;
  const shown = new WeakMap();  // box -> its text just before the user began to edit it (the value in force)
  const typed = new WeakSet();  // boxes edited since their last commit
  let handing = false;  // our own input event, handed on to the page's components
  const isBox = (e) => e instanceof HTMLInputElement && e.classList.contains("mantine-NumberInput-input");
  const reads = (text) => text.trim() !== "" && Number.isFinite(Number(text));
  const setText = (box, text) => Object.getOwnPropertyDescriptor(HTMLInputElement.prototype, "value").set.call(box, text);
  let note = null;
  const say = (text) => {
    if (note) note.remove();
    note = document.createElement("div");
    note.className = "tsmc-box-note";
    note.textContent = text;
    document.body.appendChild(note);
    const mine = note;
    setTimeout(() => mine.remove(), 8000);
  };
  const hand = (box) => {  // the box's text to the page's components (and so to the server, if it changed)
    const text = box.value;
    handing = true;
    try {  // as an emptied box, then the text pasted in: the box's component takes a jump like "2" to "2.5" no other way
      setText(box, "");
      box.dispatchEvent(new Event("input", { bubbles: true }));  // (an empty box sends nothing)
      setText(box, text);
      box.dispatchEvent(new Event("input", { bubbles: true }));
    } finally { handing = false; }
  };
  const commit = (box) => {
    const text = box.value, back = shown.get(box), wasTyped = typed.delete(box);
    if (!reads(text)) {  // (some keys, "-" among them, reach the box's component without an input event)
      if (back === undefined || !reads(back)) return;
      setText(box, back);
      hand(box);  // the component holds the box's value again (the server hears no change)
      say((text.trim() === "" ? "not a number" : "\u201c" + text + "\u201d is not a number") + ": back to " + back + " (not run)");
      return;
    }
    if (wasTyped) hand(box);
  };
  document.addEventListener("beforeinput", (e) => {  // before the first edit changes the text (a key, a paste)
    if (isBox(e.target) && !typed.has(e.target)) shown.set(e.target, e.target.value);
  }, true);
  document.addEventListener("input", (e) => {
    if (!isBox(e.target) || handing) return;
    typed.add(e.target);
    e.stopImmediatePropagation();  // the key stays in the page: nothing is sent before a commit
  }, true);
  document.addEventListener("keydown", (e) => {
    if (!isBox(e.target)) return;
    if (e.key === "Enter") commit(e.target);
    else if (e.key.length === 1 && !e.ctrlKey && !e.metaKey && !/[0-9.eE+\-]/.test(e.key)) {
      e.preventDefault();
      say("“" + e.key + "”: a number box takes digits, “.”, “-” and “e”");
    }
  }, true);
  document.addEventListener("focusout", (e) => {
    if (!isBox(e.target)) return;
    commit(e.target);
    e.stopImmediatePropagation();  // no clamp to the slider's range on leaving: the server says what is wrong
  }, true);
}
"""
NOTE_STYLE = (".tsmc-box-note { position: fixed; left: 1em; bottom: 1em; z-index: 1000; pointer-events: none; "
              "background: #fff5f5; color: #c92a2a; border: 1px solid #c92a2a; border-radius: 4px; padding: 0.3em 0.6em; }")


def run_in_page(script: str, **data: str) -> str:
    """An invisible element whose image fails to load at once (``data:,`` is no image) and so runs
    ``script`` in the page, each time the element is rendered anew (``this``: the image, ``data``
    its ``data-*`` attributes): how the page runs our scripts under its CSP."""
    attrs = "".join(f' data-{k}="{html.escape(v, quote=True)}"' for k, v in data.items())
    return f'<img alt="" src="data:," style="display:none"{attrs} onerror="{html.escape(script, quote=True)}">'


def box_script() -> str:
    """The HTML that runs :data:`BOX_SCRIPT` once in the page (its note's style is in the page's
    stylesheet, :func:`app.ui.views.style.page_stylesheet`)."""
    return run_in_page(BOX_SCRIPT)


WHOLE_DIGITS = 6  # decimals a whole-number box takes, so that a fraction reaches the server


def add_whole(gui: Any, label: str, maximum: int = 2**31 - 1, **kwargs: Any) -> Any:
    """A number box for a whole number 0 to ``maximum`` (a seed), step 1, that takes decimals
    (float-typed: a fraction or NaN from a client reaches :func:`whole`, which says what is wrong;
    an int-typed handle is cast by viser, 1.5 silently to 1)."""
    box = gui.add_number(label, 0.0, min=0, max=maximum, step=1.0, **kwargs)
    box.precision = WHOLE_DIGITS
    return box


def whole(value: Any, name: str) -> int:
    """``value`` as an int; ValueError naming ``name`` if it is not a whole number."""
    if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
            and float(value).is_integer()):
        raise ValueError(f"{name}: must be a whole number, got {value!r}")
    return int(value)
