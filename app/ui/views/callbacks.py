"""The one guard every GUI callback of a tab runs through, and the check of what its page sends
(issue 35: letters or None in a slider, unknown dropdown values, ``int()`` of NaN, a 309-digit
budget raised in a callback: a traceback in the server's log and nothing on the page).

Two gates, one module:

* **The door** (:meth:`Guard.watch`, on the tab's GUI): a value the page sends for a control is
  checked before viser takes it. Only its ``value`` is taken (viser's page sends nothing else; a
  client that sent a slider's ``max`` widened the range the panel checks against), and it must
  be of the control's kind: a number for a number box or a slider (not a bool; a whole finite
  one for an int-typed control, which viser would cast: 1.5 silently to 1, NaN with a
  traceback), a bool for a checkbox, text for a text box (at most :data:`MAX_TEXT` characters),
  one of its options for a dropdown or a button group. A number of a control the panel's edit
  path does not check (:attr:`Guard.panel`: those are refused there, :mod:`app.ui.tab.edits`)
  must also be finite, within the control's range and whole where its step is (a seed, a count).
* **The callbacks** (:func:`on`): every ``on_update`` / ``on_click`` / ``on_upload`` of the UI is
  registered through :func:`on` (viser keeps the three in one list), and work a callback leaves
  for later runs through :func:`run` (the edit path's coalesced read); an exception in either is
  caught there.

What is refused or raised is said on the tab, as "<field>: <why>" (:data:`Guard.say`: the tab
says it where it belongs, as "not run: …"), its numbers short (:func:`short_numbers`: a 309-digit
number as 1.00e+308), and in one log line (the ``tsmc-lab`` logger, warning); the control shows
what is in force: the page is sent the control's value again, and a control whose callback raised
is put back to the value its callbacks last took (the panel's controls: to the scenario in force,
which the tab does). The guard of a tab is found from the handle (:meth:`Guard.attach`), so views
register callbacks with :func:`on` without being handed it.
"""
from __future__ import annotations

import inspect
import logging
import math
import re
import threading
from typing import Any, Callable

from viser import _messages

from .boxes import WHOLE_DIGITS

LOG = logging.getLogger("tsmc-lab")
MAX_TEXT = 16_384  # characters of a text box's value (a preset code is at most 8192)
DIGITS = 20  # a number written with more digits than this is shown short (a float's repr has at most 17)
_LONG = re.compile(r"(?<![\d.])(\d{%d,})(?:\.\d+)?" % (DIGITS + 1))
_MARK = "_tsmc_guarded"


def short_numbers(text: str) -> str:
    """``text`` with every number of more than :data:`DIGITS` digits written short: 10**308 as
    1.00e+308 (its digits cut, not converted: a 400-digit number is no float)."""
    return _LONG.sub(lambda m: f"{m[1][0]}.{m[1][1:3]}e+{len(m[1]) - 1}", text)


def shown(value: Any) -> str:
    """``value`` as a refusal names it (``repr``, numbers short)."""
    return short_numbers(repr(value))


def label_of(handle: Any) -> str:
    """The name a refusal gives ``handle``: its label, or a scene node's name."""
    label = getattr(handle, "label", None)
    if not label:
        impl = getattr(handle, "_impl", None)
        label = getattr(impl, "name", None) or type(handle).__name__
    return str(label)


def why(exc: BaseException) -> str:
    """What an exception says: a ValueError's own text (the core's and the tab's name the field
    and its range), else its kind too (it was not expected)."""
    text = str(exc) or type(exc).__name__
    return text if isinstance(exc, ValueError) else f"{type(exc).__name__}: {text}"


class Guard:
    """A tab's guard. ``say(handle, message)`` tells the tab "<field>: <why>" about ``handle``
    (the tab says "not run: " before it, where the control belongs); ``panel``: the ids of the
    controls the tab's edit path checks and puts back itself (their numbers are not range-checked
    at the door, and a failure does not reset them here)."""

    def __init__(self, say: Callable[[Any, str], None]):
        self.say = say
        self.panel: set[int] = set()
        self._good: dict[int, Any] = {}  # id(handle) -> the value its callbacks last took
        self._restoring = threading.local()

    # ---- where it is --------------------------------------------------------------------------
    def attach(self, target: Any) -> None:
        """Be the guard of ``target``'s GUI and scene (a viser client or server; a second Session
        on one GUI, as tests make, takes it over) and watch what its page sends."""
        target.gui._tsmc_guard = self
        target.scene._tsmc_guard = self
        self.watch(target.gui)

    @staticmethod
    def of(handle: Any) -> "Guard | None":
        """The guard of the tab ``handle`` belongs to (None: no tab guards it)."""
        impl = getattr(handle, "_impl", None)
        api = getattr(impl, "gui_api", None) or getattr(impl, "api", None)
        return getattr(api, "_tsmc_guard", None)

    # ---- the door -----------------------------------------------------------------------------
    def watch(self, gui: Any) -> None:
        """Check every GuiUpdateMessage of ``gui``'s page before viser's handler takes it (see the
        module docstring); once per GUI (the handler reads the GUI's guard at each message)."""
        if getattr(gui, "_tsmc_watched", False):
            return
        gui._tsmc_watched = True
        ws, take, handles = gui._websock_interface, gui._handle_gui_updates, gui._gui_input_handle_from_uuid

        async def checked(client_id: Any, message: Any) -> None:
            handle = handles.get(message.uuid)
            guard = getattr(gui, "_tsmc_guard", None)
            if handle is None or guard is None:
                return await take(client_id, message)
            if "value" not in message.updates:
                return None  # nothing the page sends: a control's range, options or label are the server's
            refusal = guard.unfit(handle, message.updates["value"])
            if refusal is not None:
                guard.refused(handle, refusal, resend=True)
                return None
            return await take(client_id, _messages.GuiUpdateMessage(message.uuid, {"value": message.updates["value"]}))

        ws.unregister_handler(_messages.GuiUpdateMessage, take)
        ws.register_handler(_messages.GuiUpdateMessage, checked)

    def unfit(self, handle: Any, value: Any) -> str | None:
        """Why ``handle`` cannot take ``value`` from a page ("<field>: <why>"), or None."""
        name, current = label_of(handle), handle._impl.value
        options = getattr(handle, "options", None)  # a dropdown's, a button group's (a click names its button)
        if options is not None:
            return None if isinstance(value, str) and value in options else f"{name}: {shown(value)} is not one of its options"
        if handle._impl.is_button:
            return None
        if isinstance(current, bool):
            return None if isinstance(value, bool) else f"{name}: {shown(value)} is not a tick (true or false)"
        if isinstance(current, str):
            if not isinstance(value, str):
                return f"{name}: {shown(value)} is not text"
            return None if len(value) <= MAX_TEXT else f"{name}: {len(value)} characters, more than {MAX_TEXT}"
        if not isinstance(current, (int, float)):
            return None  # (no such control in the tab; viser's own cast decides)
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            return f"{name}: {shown(value)} is not a number"
        whole = isinstance(current, int) or _whole_box(handle)
        if isinstance(current, int) or id(handle) not in self.panel:  # (the panel refuses its own: edits.py)
            return number_refusal(name, value, getattr(handle, "min", None), getattr(handle, "max", None), whole)
        return None

    # ---- the callbacks ------------------------------------------------------------------------
    def took(self, handle: Any) -> None:
        """``handle``'s callbacks took its value: it is the one in force."""
        value = getattr(handle, "value", None)
        if not _is_button(handle) and isinstance(value, (bool, int, float, str)):
            self._good[id(handle)] = value

    def failed(self, handle: Any, exc: BaseException) -> None:
        """A callback of ``handle`` (or work it left for later) raised ``exc``."""
        self.refused(handle, f"{label_of(handle)}: {why(exc)}", resend=False)

    def refused(self, handle: Any, message: str, resend: bool) -> None:
        """Say ``message`` on the tab and in one log line; the control shows what is in force
        (``resend``: the page is sent its value again, the server's never changed)."""
        message = short_numbers(message)
        LOG.warning("tsmc-lab: not run: %s", message)
        try:
            if resend:
                _resend(handle)
            elif id(handle) not in self.panel:
                self.put_back(handle)
            self.say(handle, message)
        except Exception as exc:  # the tab may be closing: the log line is what is left
            LOG.warning("tsmc-lab: could not say %r on the tab: %s", message, why(exc))

    def put_back(self, handle: Any) -> None:
        """``handle`` back to the value its callbacks last took (its callbacks do not run)."""
        if _is_button(handle) or id(handle) not in self._good:
            return
        good = self._good[id(handle)]
        if good != getattr(handle, "value", good):
            self._restoring.on = True
            try:
                handle.value = good
            finally:
                self._restoring.on = False

    def restoring(self) -> bool:
        """True while this thread puts a control back (its callbacks are not run for it)."""
        return getattr(self._restoring, "on", False)


def number_refusal(name: str, value: float, lo: float | None, hi: float | None, whole: bool = False) -> str | None:
    """Why ``value`` is no value of the number control ``name`` (range [``lo``, ``hi``], ``whole``
    numbers only), as "<field>: <why>"; None if it is one."""
    if not math.isfinite(value):
        return f"{name}: {shown(value)} is not a number"
    if whole and not float(value).is_integer():
        return f"{name}: must be a whole number, got {shown(value)}"
    if hi is not None and value > hi:
        return f"{name}: at most {_bound(hi)} (got {short_numbers(f'{value:g}')})"
    if lo is not None and value < lo:
        return f"{name}: at least {_bound(lo)} (got {short_numbers(f'{value:g}')})"
    return None


def _bound(x: float) -> str:
    """A control's bound as a refusal says it: whole ones in full (a seed's 2147483647), others short."""
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"


def on(handle: Any, fn: Callable[[Any], Any]) -> Callable[[Any], Any]:
    """Register ``fn(event)`` as a callback of ``handle`` (a control's update, a button's click, an
    upload; a scene node's click or a transform control's move), through the guard of its tab:
    an exception is said and logged, and the control put back (see the module docstring). An
    ``async`` ``fn`` stays ``async`` (viser runs it on the event loop, in order)."""
    if inspect.iscoroutinefunction(fn):
        async def guarded(event: Any) -> None:
            guard = Guard.of(handle)
            if guard is not None and guard.restoring():
                return
            try:
                await fn(event)
            except Exception as exc:
                _failed(handle, exc)
            else:
                _took(handle)
    else:
        def guarded(event: Any) -> None:  # type: ignore[misc]
            guard = Guard.of(handle)
            if guard is not None and guard.restoring():
                return
            try:
                fn(event)
            except Exception as exc:
                _failed(handle, exc)
            else:
                _took(handle)
    setattr(guarded, _MARK, True)
    register = getattr(handle, "on_update", None) or getattr(handle, "on_click", None) or handle.on_upload
    register(guarded)
    _took(handle)
    return guarded


def run(handle: Any, fn: Callable[[], Any]) -> None:
    """``fn()``, work a callback of ``handle`` left for later, through the same guard (None
    ``handle``: work the tab started itself, whose exception goes on)."""
    if handle is None:
        fn()
        return
    try:
        fn()
    except Exception as exc:
        _failed(handle, exc)


def controls_made(gui: Any, build: Callable[[], Any]) -> tuple[Any, set[int]]:
    """``build()`` and the ids of the controls it added to ``gui`` (a view's own, so that the
    tab says their refusals in that view)."""
    before = set(gui._gui_input_handle_from_uuid)
    made = build()
    return made, {id(h) for uuid, h in list(gui._gui_input_handle_from_uuid.items()) if uuid not in before}


def guarded(fn: Any) -> bool:
    """Whether ``fn`` is a callback registered through :func:`on` (tests check every one is)."""
    return getattr(fn, _MARK, False)


def _failed(handle: Any, exc: BaseException) -> None:
    guard = Guard.of(handle)
    if guard is not None:
        guard.failed(handle, exc)
    else:
        LOG.warning("tsmc-lab: not run: %s", short_numbers(f"{label_of(handle)}: {why(exc)}"))


def _took(handle: Any) -> None:
    guard = Guard.of(handle)
    if guard is not None:
        guard.took(handle)


def _is_button(handle: Any) -> bool:
    impl = getattr(handle, "_impl", None)
    return bool(getattr(impl, "is_button", True)) or not hasattr(handle, "value")


def _whole_box(handle: Any) -> bool:
    """A box for a whole number (:func:`app.ui.views.boxes.add_whole`: a seed) takes whole numbers only."""
    return getattr(handle, "step", None) == 1 and getattr(handle, "precision", None) == WHOLE_DIGITS


def _resend(handle: Any) -> None:
    """Send the page ``handle``'s value again (a refused value left the server's as it was, while
    the page shows what was sent)."""
    impl = handle._impl
    impl.gui_api._websock_interface.queue_message(_messages.GuiUpdateMessage(impl.uuid, {"value": impl.value}))
