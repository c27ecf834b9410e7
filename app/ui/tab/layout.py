"""The layout of a tab's page, decided once, when the tab connects, from the window the page
reported with its websocket request (:mod:`app.ui.web.page`), and then held.

At connect the page has docked nothing yet; the server sends the whole layout in the tab's first
messages, so the page draws it right the first time: the controls docked left, the results docked
right — one column, or on a window of at least :data:`WIDE` px a second one ("phase portraits"
above "all numbers") — and the 3D view between them. Nothing is docked or undocked later: the
text size (screen or projector) changes widths only, and a plot takes its width from its box
(uPlot follows its container). A page that sends no size (a browserless client, a page loaded
before the server's gate was up) gets one column. A window resized by a lot after the tab opened
keeps its layout until it is reloaded (decided: docs/using.md).

Why not from the 3D canvas's reports, as before: they come in device pixels scaled by the page's
adaptive resolution (a 1280 px window on a 2× screen reports 2560, or 1920 when the page is slow),
and they change while the columns dock, so the layout was negotiated against the page's own
docking, and on a busy machine it passed through broken states for 20–50 s (issue 31).
"""
from __future__ import annotations

from dataclasses import dataclass

from ..views.style import SIZES

WIDE = 1800  # CSS px: a window this wide gets the second results column (normal text: 360 + 2 × 470 leave 500 px of 3D view)
NARROW_VIEW = 600  # CSS px: a 3D view narrower than this gets its panel minimized (it covered half of it at 1280 px)


@dataclass(frozen=True)
class Layout:
    """A tab's layout: the window it was decided for (CSS px; None: not reported) and whether it
    has the second results column."""

    window: tuple[int, int] | None
    wide: bool

    def columns(self, size: str) -> int:
        """The results columns' total width (CSS px) at text size ``size``."""
        return SIZES[size][1] * (2 if self.wide else 1)

    def view(self, size: str) -> int | None:
        """The 3D view's width (CSS px) at text size ``size``: the window less the docked columns
        (None when the window is not known)."""
        if self.window is None:
            return None
        return self.window[0] - SIZES[size][2] - self.columns(size)

    def plot_height(self) -> int | None:
        """The height (px) of a time plot at screen text size, from the window's height: the e and σ
        plots under the status, the metric row and the legend in one column (≈ 450 px of a window
        besides two plots), all four in the first of two columns (≈ 400 px besides four plots and
        their ≈ 48 px of title and frame each); None (the plots' default) without a window."""
        if self.window is None:
            return None
        height = self.window[1]
        h = (height - 400) // 4 - 48 if self.wide else (height - 450) // 2
        return int(min(max(h, 100), 200))

    def narrow_view(self, size: str) -> bool:
        """Whether the 3D view is too narrow for its panel to stay open (:data:`NARROW_VIEW`)."""
        view = self.view(size)
        return view is not None and view < NARROW_VIEW


def layout_for(window: tuple[int, int] | None) -> Layout:
    """The layout for a page whose window is ``window`` (CSS px, from :func:`app.ui.web.page.window_of`)."""
    return Layout(window, window is not None and window[0] >= WIDE)
