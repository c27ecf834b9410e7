"""The share of the web server's process that live arms may use together (issue 25's budget).

Live loops are threads of the web server's process and share its one GIL; :data:`BUDGET` gives
each live tab its arm's share (:func:`live_cost`, measured in bench/bench_live.py) and refuses a
new arm when the shares would pass :data:`LIVE_BUDGET`.
"""
from __future__ import annotations

import threading

def live_cost(dof: int) -> float:
    """The server-process CPU share (cores) of one live arm with ``dof`` joints: a fit of
    bench/bench_live.py's browserless figures (planar 0.13, PUMA 0.19, Panda 0.32 of a core)."""
    return 0.06 + 0.035 * dof


class Budget:
    """The share of the server process that live arms may use together: one share per owner (a
    tab), under a lock. Live loops are threads of the web server's process and share its one
    GIL: bench_live holds real time up to ≈ 0.8 of a core (16 planar tabs); :data:`LIVE_BUDGET`
    keeps the rest of the process for the websocket, the page and the batch results.

    Idempotent per owner: :meth:`take` sets the owner's share (again: replaces it), :meth:`give`
    frees it (again: nothing), so no sequence of a tab's calls can count its arm twice."""

    def __init__(self, limit: float):
        self.limit = limit
        self._shares: dict[int, float] = {}
        self._lock = threading.Lock()

    @property
    def used(self) -> float:
        """The cores the owners hold together."""
        with self._lock:
            return sum(self._shares.values())

    def take(self, owner: object, cost: float) -> bool:
        """``owner``'s share becomes ``cost`` if the others leave room for it (else False, and
        its share stays what it was)."""
        with self._lock:
            others = sum(c for o, c in self._shares.items() if o != id(owner))
            if others + cost > self.limit + 1e-9:
                return False
            self._shares[id(owner)] = cost
            return True

    def give(self, owner: object) -> None:
        """``owner`` holds nothing any more."""
        with self._lock:
            self._shares.pop(id(owner), None)

    def held(self, owner: object) -> float:
        """``owner``'s share (0 if none)."""
        with self._lock:
            return self._shares.get(id(owner), 0.0)


LIVE_BUDGET = 0.6  # cores: 4 planar arms, 3 PUMA, 1 Panda (+ a planar one) at once
BUDGET = Budget(LIVE_BUDGET)
