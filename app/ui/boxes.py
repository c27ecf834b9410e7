"""Number boxes: what the page does with text that is not a number, and boxes for whole numbers.

viser's number boxes (a slider's box, ``add_number``) send a value only when their text reads as
a finite number: "abc", "-" or an emptied box send nothing, so the server cannot tell, and the
box stayed blank (or showed the junk) while the run on show kept the last valid value (issue 24).
:data:`BOX_SCRIPT` is a few lines of script for the page, carried by an HTML element
(:func:`box_script`): when a number box loses the focus (or Enter is pressed) with such text, the
box shows its last valid value again and a note says why ("not a number: back to 5 (not run)"; the
box drops letters as they are typed, so "abc" leaves it empty), for 8 s at the bottom left of the page. It changes no value, so the server hears nothing (the value is the one it has). It
runs as an inline event handler (as does :mod:`app.ui.spotlight`'s), which the page's
Content-Security-Policy allows for viser's own inline loader (``'unsafe-inline'``, no ``eval``).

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
  const last = new WeakMap();
  const isBox = (e) => e instanceof HTMLInputElement && e.classList.contains("mantine-NumberInput-input");
  const reads = (text) => text.trim() !== "" && Number.isFinite(Number(text));
  const setText = (box, text) => {
    Object.getOwnPropertyDescriptor(HTMLInputElement.prototype, "value").set.call(box, text);
    box.dispatchEvent(new Event("input", { bubbles: true }));
  };
  const remember = (e) => { if (isBox(e.target) && reads(e.target.value)) last.set(e.target, e.target.value); };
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
  const check = (box) => {
    if (!isBox(box) || reads(box.value) || !last.has(box)) return;
    const typed = box.value, back = last.get(box);
    setText(box, back);
    say((typed.trim() === "" ? "not a number" : "\u201c" + typed + "\u201d is not a number") + ": back to " + back + " (not run)");
  };
  document.addEventListener("focusin", remember, true);
  document.addEventListener("input", remember, true);
  document.addEventListener("focusout", (e) => check(e.target), true);
  document.addEventListener("keydown", (e) => { if (e.key === "Enter") check(e.target); }, true);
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
    """The HTML that runs :data:`BOX_SCRIPT` once in the page and styles its note."""
    return f"<style>{NOTE_STYLE}</style>" + run_in_page(BOX_SCRIPT)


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
