"""Compare mode of a tab: case B (another controller's, or the panel's gains frozen, or the gains a
tuning started from) runs in A's situation after every change, its effort matched to A's if asked
(B's effort menu: app.core's EFFORTS), shown beside A in the metric row, dashed on the plots and
as the green arm in the 3D view."""
from __future__ import annotations

from typing import Any

from ...core import Scenario, switch_controller
from ..views.table import describe
from .controls import CONTROLLER_KEYS, EFFORT_MENU


class CompareMode:
    """The compare mode of one tab (``tab``: its :class:`~app.ui.tab.session.Session`)."""

    def __init__(self, tab: Any):
        self.tab = tab

    def start(self, b: Scenario) -> None:
        """Compare the panel's scenario (A) with ``b``'s controller and gains (B)."""
        self.tab.results.build(b.dof, compare=True)
        self.tab.scene.show_b(True)
        self.tab.controls.compare_off.visible = True
        self.tab.controls.b_summary.content = f"**B**: {describe(b)}"
        self.tab.runs.set_compare(b, EFFORT_MENU.get(self.tab.controls.effort.value))

    def tuned(self, a: Scenario, b: Scenario) -> None:
        """A = ``a`` in the panel, B = ``b``'s gains as they are (a tuning against what was there)."""
        with self.tab._silently():
            self.tab.controls.effort.value = "as set"
        self.tab.apply(a)
        self.start(b)
        self.tab.controls.open_tab("Run")  # where the comparison is (issue 33: it stayed on the Tune tab)

    def restart(self) -> None:
        if self.tab.runs.b_side is not None:
            self.tab.runs.set_compare(self.tab.runs.b_side, EFFORT_MENU.get(self.tab.controls.effort.value))

    def stop(self, rebuild: bool = True) -> None:
        """Compare mode off; the plots are rebuilt for A alone unless the caller rebuilds them
        (``rebuild`` False: one rebuild, not two — plots made and removed before the page had them
        left their updates behind in viser's buffer, "Tried to update non-existent component")."""
        self.tab.runs.set_compare(None)
        self.tab.scene.show_b(False)
        self.tab.controls.compare_off.visible = False
        self.tab.controls.b_summary.content = ""
        with self.tab._silently():
            self.tab.controls.b_controller.value = "—"
        if rebuild:
            self.tab.results.build(self.tab.runs.wanted.dof if self.tab.runs.wanted else 2)
            self.tab.on_extra()

    def pick_b(self) -> None:
        choice = self.tab.controls.b_controller.value
        if self.tab._muted() or choice == "—" or self.tab.runs.wanted is None:
            return
        self.start(switch_controller(self.tab.runs.wanted, CONTROLLER_KEYS[choice]))
