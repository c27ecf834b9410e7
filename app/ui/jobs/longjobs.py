"""Long jobs of a tab: the gain map, the robustness study and the tuning, in the results column's tabs.

At most one runs per tab (a new one replaces it); they go to the shared scheduler as ``sweep``
jobs, which run one at a time across the server, taking turns of a few seconds
(:mod:`app.ui.jobs.turns`), and never take the last worker from interactive runs
(:mod:`app.ui.jobs.scheduler`); while one waits for its first turn, its status says its place in
the queue, and between turns that it is paused. A gain map runs in slices of rows in a worker's child
process (:func:`app.core.studies.sweep.map_in_slices`; if that process dies mid-slice, the slice runs
once more on a fresh one and its status says so); a study drives dask in waves
(:func:`app.core.studies.montecarlo.study`); a tuning drives the worker's runner, a generation per
call (:func:`app.core.studies.tune.tune`).
"""
from __future__ import annotations

import dataclasses
from typing import Any, Callable

from ...core import Scenario
from .gainmap import GainMapView
from .robustness import RobustnessView
from .scheduler import Job, Scheduler
from .tuning import TuneView
from ..views.callbacks import controls_made, on


class LongJobs:
    def __init__(self, gui: Any, scene: Any, map_tab: Any, study_tab: Any, tune_tab: Any, scheduler: Scheduler, key: Any,
                 load: Callable[[Scenario], None], study_client: Callable[[], Any],
                 compare: Callable[[Scenario, Scenario], None], owner: Any = None):
        self.scheduler, self.key, self.study_client = scheduler, key, study_client
        self.owner = owner  # the tab's client address: long jobs are capped and fair per owner (scheduler.py)
        with map_tab:
            self.gainmap, map_controls = controls_made(gui, lambda: GainMapView(gui, scene, load))
        with study_tab:
            self.robust, study_controls = controls_made(gui, lambda: RobustnessView(gui))
        with tune_tab:
            self.tuner, tune_controls = controls_made(gui, lambda: TuneView(gui, load, compare))
        self._controls_of = [(map_controls, self.gainmap), (study_controls, self.robust), (tune_controls, self.tuner)]
        self.job: Job | None = None
        self.view: Any = None
        self.current: Callable[[], Scenario | None] = lambda: None  # the scenario the panel shows (set by the session)
        on(self.gainmap.run, lambda _e: self.start_map())
        on(self.gainmap.cancel, lambda _e: self.cancel())
        on(self.robust.run, lambda _e: self.start_study())
        on(self.robust.cancel, lambda _e: self.cancel())
        on(self.tuner.run, lambda _e: self.start_tune())
        on(self.tuner.cancel, lambda _e: self.cancel())

    def start_map(self) -> None:
        """Sweep the gain map's two gains around the current scenario."""
        base = self.current()
        if base is not None:
            self._start(self.gainmap, lambda: {"drive": self.gainmap.driver(base)}, base)

    def start_study(self) -> None:
        """Monte Carlo of the chosen controllers around the current scenario, through dask."""
        base = self.current()
        if base is not None:
            self._start(self.robust, lambda: {"run": self.robust.runner(base, self.study_client)}, base)

    def start_tune(self) -> None:
        """Tune the free gains of the current scenario (the Tune tab's settings)."""
        base = self.current()
        if base is not None:
            self._start(self.tuner, lambda: {"drive": self.tuner.driver(base)}, base)

    def _start(self, view: Any, make_work: Callable[[], dict[str, Any]], base: Scenario) -> None:
        """Queue a long job; ``make_work()`` gives its ``remote``, ``run`` or ``drive`` (see :class:`Job`)."""
        full = self.scheduler.long_refusal(self.key, self.owner)  # the queue's place first: its own job goes on
        if full is not None:
            view.refuse(full)
            return
        try:
            work = make_work()
        except ValueError as exc:  # said before the status of a job that runs, which goes on (issue 35)
            view.refuse(str(exc))
            return
        self.cancel()  # a new long job replaces the running one
        job = Job(self.key, "sweep", dataclasses.replace(base), self._done, self._progress, self._error, self._queued,
                  on_started=self._turn, on_retry=self._retry, owner=self.owner, **work)
        self.job, self.view = job, view
        view.started()
        refusal = self.scheduler.submit(job)
        if refusal is not None:  # (another tab took the last place meanwhile)
            self.job = None
            view.stopped("not queued")
            view.refuse(refusal)

    def cancel(self) -> None:
        if self.job is not None:
            self.scheduler.cancel(self.key, "sweep")
            self.view.stopped("cancelled")
            self.job = None

    def view_of(self, handle: Any) -> Any:
        """The long-job view whose control ``handle`` is (None: not one of theirs)."""
        return next((view for made, view in self._controls_of if id(handle) in made), None)

    def _queued(self, job: Job, ahead: int) -> None:
        if job is not self.job:
            return
        jobs = f"{ahead} long job{'s' * (ahead != 1)}"
        if not job.started:
            self.view.say("starting…" if ahead == 0 else
                          f"queued: {jobs} ahead (one runs at a time on this server, in turns of a few seconds)")
        else:  # between its turns
            self.view.say(f"paused at {self.view.progress.value:.0f} %: {jobs} take{'s' * (ahead == 1)} a turn first "
                          "(long jobs share this server in turns of a few seconds)")

    def _turn(self, job: Job) -> None:
        """A turn starts (the first, or after a pause): the status says the job runs."""
        if job is self.job:
            self.view.progressed(self.view.progress.value / 100.0)

    def _progress(self, job: Job, fraction: float, snapshot: Any) -> None:
        if job is self.job:
            self.view.progressed(fraction, snapshot)

    def _retry(self, job: Job, why: str) -> None:
        if job is self.job:
            self.view.again(why)

    def _done(self, job: Job, result: Any) -> None:
        if job is self.job:
            self.job = None
            self.view.show(result)

    def _error(self, job: Job, text: str) -> bool:
        """Show a long job's error; True if ``job`` was this tab's long job."""
        if job is not self.job:
            return False
        self.job = None
        self.view.stopped("error: " + text.strip().splitlines()[-1])
        return True

    def clear(self) -> None:
        """Another robot: its maps and studies do not apply (issue 24: the Study tab kept the
        other robot's results)."""
        self.cancel()
        self.gainmap.clear()
        self.robust.clear()
        self.tuner.clear()
