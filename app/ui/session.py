"""One browser tab: its panel, 3D scene, plots, metrics table, worker and animation loop.

Threads: viser runs GUI callbacks in a pool; they only read the controls and submit a job to
the shared :class:`Scheduler` (newest parameters win). A worker streams partial results
(≤ 4 plot updates/s) and the final one; results of any job but the newest are dropped. Each
finished run is re-run at dt/2 in the background and the table marks metrics that change by
more than 2 %. A small animation thread poses the arm at ~30 frames/s.
"""
from __future__ import annotations

import contextlib
import dataclasses
import threading
import time
from typing import Any, Callable


from ..core import Result, Scenario, paper_scenario, robot_spec
from ..core.compare import same_conditions
from ..core.accuracy import compare
from ..core.accurate import simulate_accurate
from ..core.export import to_csv, to_json
from ..core.notes import notes
from ..core.presets import decode, encode, from_preset_json, to_preset_json
from .gainmap import GainMapView
from .links import share_link
from .robustness import RobustnessView
from .panel import CONTROLLER_TITLES, Panel
from .plots import Plots
from .scene import ArmScene
from .scheduler import Job, Scheduler
from .table import compare_markdown, describe, metrics_markdown, status_line

FPS = 30.0
STREAM_PERIOD = 0.25  # s between streamed plot updates while a run is going


class Session:
    def __init__(
        self,
        target: Any,
        robot: str = "planar_rr",
        scheduler: Scheduler | None = None,
        host: str = "127.0.0.1:8080",
        preset_code: str | None = None,
        study_client: Callable[[], Any] | None = None,
    ):
        """``host`` is how the browser reached us (for share links); ``preset_code`` a code from
        the tab's link (see :mod:`app.ui.links`), applied instead of the paper preset;
        ``study_client()`` gives the dask client of robustness studies (None: run in-process)."""
        self.study_client = study_client or (lambda: None)
        self.target = target
        self.host = host
        self._own_scheduler = scheduler is None
        self.scheduler = scheduler if scheduler is not None else Scheduler(workers=1)
        self._job: Job | None = None  # the newest main job
        self._check: Job | None = None  # the dt/2 check of the shown result
        self._wanted: Scenario | None = None
        self.convergence: list[dict[str, bool]] | None = None
        self._queued_at: int | None = None
        self.gui = target.gui
        self.panel = Panel(self.gui)
        self.plots = Plots(self.gui)
        self.scene = ArmScene(target)
        with self.panel.map_tab:
            self.gainmap = GainMapView(self.gui, target.scene, self.apply)
        with self.panel.robust_tab:
            self.robust = RobustnessView(self.gui)
        self._long: Job | None = None  # the running gain map or study
        self._long_view: Any = None
        self.result: Result | None = None
        self.compare_b: Scenario | None = None  # compare mode: case B's controller side
        self.result_b: Result | None = None
        self._job_b: Job | None = None
        self.frames_sent = 0
        self.streamed = 0  # partial results pushed to the plots
        self._quiet = threading.local()  # per thread: setting a handle from Python runs its
        # callbacks synchronously in *that* thread, so only that thread's callbacks are muted
        self._last_stream = 0.0
        self._play_t = 0.0
        self._closed = threading.Event()
        self._wire()
        first = paper_scenario(robot)
        if preset_code:
            try:
                first = decode(preset_code)
            except ValueError as exc:
                self._notify("Preset link not loaded", str(exc), "red")
        self.apply(first)
        self._animator = threading.Thread(target=self._animate, name="animate", daemon=True)
        self._animator.start()

    # ---- wiring -------------------------------------------------------------------------
    def _wire(self) -> None:
        p = self.panel
        for handle in p.inputs():
            handle.on_update(lambda _event: self._changed())
        p.robot.on_update(lambda _event: None if self._muted() else self.apply(paper_scenario(p.robot_name())))
        p.reset.on_click(lambda _event: self.apply(paper_scenario(p.robot_name())))
        p.time.on_update(lambda _event: self._scrub())
        p.download_csv.on_click(lambda event: self._download(event, "csv"))
        p.save_preset.on_click(lambda event: self._save_preset(event))
        p.load_preset.on_upload(lambda event: self._load_preset(event.target.value.content))
        p.share.on_click(lambda _event: self._share())
        p.apply_code.on_click(lambda _event: self._load_code(p.code.value))
        for i, button in enumerate(p.note_buttons):
            button.on_click(lambda _event, i=i: self._try_note(i))
        p.download_json.on_click(lambda event: self._download(event, "json"))
        p.freeze_b.on_click(lambda _event: self._wanted and self.start_compare(self._wanted))
        p.b_controller.on_update(lambda _event: self._pick_b())
        p.compare_off.on_click(lambda _event: self.stop_compare())
        self.gainmap.run.on_click(lambda _event: self.start_sweep())
        self.gainmap.cancel.on_click(lambda _event: self.cancel_long())
        self.robust.run.on_click(lambda _event: self.start_study())
        self.robust.cancel.on_click(lambda _event: self.cancel_long())

    def apply(self, sc: Scenario) -> None:
        """Show ``sc`` in the panel (without one run per control) and run it."""
        with self._silently():
            self.panel.show(sc)
        if self.scene.robot != sc.robot:
            if self.compare_b is not None:  # B's per-joint gains do not fit another robot
                self.stop_compare()
            self.cancel_long()
            self.gainmap.clear()
            self.result = None  # the old arm's motion does not fit the new one
            self.panel.show_notes([n.text for n in notes(sc.robot)])
            self.panel.reset.label = "Reset to paper" if robot_spec(sc.robot).from_paper else "Reset to preset"
            self.scene.load(sc.robot)
            with self.panel.plots_folder:
                self.plots.build(sc.dof)
        self.submit(sc)

    def _changed(self) -> None:
        if self._muted():
            return
        try:
            sc = Scenario(**self.panel.scenario_kwargs())
        except ValueError as exc:  # the core names the field and its range
            self._status(f"not run: {exc}")
            self._notify("Invalid parameter", str(exc), "red")
            return
        self.panel.time.max = sc.duration
        self.panel.show_relevant(sc.controller, sc.dof)
        self.submit(sc)

    def submit(self, sc: Scenario) -> None:
        """Ask the scheduler for a run of ``sc`` (replacing any older request of this tab)."""
        job = Job(self, "main", sc, self._on_done, self._on_progress, self._on_error, self._on_queued)
        self._job, self._wanted, self._check = job, sc, None
        self._queued_at = None
        self._status("running…")
        self.scheduler.submit(job)
        if self.compare_b is not None:
            self._submit_b()

    # ---- long jobs: gain map, robustness study (one at a time per tab) --------------------
    def start_sweep(self) -> None:
        """Sweep the gain map's two gains around the current scenario (continuous control)."""
        if self._wanted is not None:
            base = dataclasses.replace(self._wanted, control="continuous")
            self._start_long(self.gainmap, lambda: {"remote": self.gainmap.job_call(base)}, base)

    def start_study(self) -> None:
        """Monte Carlo of the chosen controllers around the current scenario, through dask."""
        if self._wanted is not None:
            self._start_long(self.robust, lambda: {"run": self.robust.runner(self._wanted, self.study_client)}, self._wanted)

    def _start_long(self, view: Any, make_work: Callable[[], dict[str, Any]], base: Scenario) -> None:
        """Queue a long job; ``make_work()`` gives its ``remote`` or ``run`` (see :class:`Job`)."""
        try:
            work = make_work()
        except ValueError as exc:
            view.stopped(f"not run: {exc}")
            return
        self.cancel_long()  # a new long job replaces the running one
        job = Job(self, "sweep", base, self._on_long_done, self._on_long_progress, self._on_error, **work)
        self._long, self._long_view = job, view
        view.started()
        self.scheduler.submit(job)

    def cancel_long(self) -> None:
        if self._long is not None:
            self.scheduler.cancel(self, "sweep")
            self._long_view.stopped("cancelled")
            self._long = None

    def _on_long_progress(self, job: Job, fraction: float, _snapshot: Any) -> None:
        if job is self._long:
            self._long_view.progressed(fraction)

    def _on_long_done(self, job: Job, result: Any) -> None:
        if job is self._long and not self._closed.is_set():
            self._long = None
            self._long_view.show(result)

    # ---- compare mode ---------------------------------------------------------------------
    def start_compare(self, b: Scenario) -> None:
        """Compare the panel's scenario (A) with ``b``'s controller and gains (B)."""
        self.compare_b, self.result_b = b, None
        with self.panel.plots_folder:
            self.plots.build(b.dof, compare=True)
        self.scene.show_b(True)
        self.panel.compare_off.visible = True
        self.panel.b_summary.content = f"**B**: {describe(b)}"
        if self.result is not None:
            self.plots.update(self.result, None)
        self._submit_b()

    def stop_compare(self) -> None:
        self.compare_b = self.result_b = self._job_b = None
        self.scene.show_b(False)
        with self.panel.plots_folder:
            self.plots.build(self.plots.dof or (self._wanted.dof if self._wanted else 2))
        self.panel.compare_off.visible = False
        self.panel.b_summary.content = ""
        with self._silently():
            self.panel.b_controller.value = "—"
        if self.result is not None:
            self.plots.update(self.result)
            self.panel.table.content = metrics_markdown(self.result, convergence=self.convergence)

    def _pick_b(self) -> None:
        choice = self.panel.b_controller.value
        if self._muted() or choice == "—" or self._wanted is None:
            return
        self.start_compare(dataclasses.replace(self._wanted, controller=CONTROLLER_TITLES[choice]))

    def _submit_b(self) -> None:
        try:
            sc = same_conditions(self.compare_b, self._wanted)
        except ValueError as exc:
            self._notify("Compare stopped", str(exc), "red")
            self.stop_compare()
            return
        if self.result_b is not None and self.result_b.scenario == sc:
            return  # B's situation did not change
        self.result_b = None
        self._job_b = Job(self, "compare", sc, self._on_done_b, on_error=self._on_error)
        self.scheduler.submit(self._job_b)

    def _on_done_b(self, job: Job, res: Result) -> None:
        if job is not self._job_b or self._closed.is_set():
            return
        try:
            if self.result is not None and self.result.scenario == self._wanted:
                self.plots.update(self.result, res)
                self.panel.table.content = compare_markdown(self.result, res)
        finally:  # set last: who waits for result_b then finds the table written
            self.result_b = res

    # ---- worker callbacks (worker thread) -----------------------------------------------
    def _on_queued(self, job: Job, ahead: int) -> None:
        if job is self._job and not job.started and ahead != self._queued_at:
            self._queued_at = ahead
            self._status(f"queued ({ahead} ahead)" if ahead else "queued (next)")

    def _on_progress(self, job: Job, fraction: float, snapshot) -> None:
        if job is not self._job:
            return
        self.panel.progress.value = 100.0 * fraction
        now = time.perf_counter()
        if now - self._last_stream >= STREAM_PERIOD or self._last_stream == 0.0:
            self._last_stream = now
            part = snapshot()
            if job is self._job:
                self.plots.update(part)
                self.streamed += 1
                self._status(f"running: t = {part.t_end:.2f} s of {part.scenario.duration:g} s")

    def _on_done(self, job: Job, res: Result) -> None:
        if job is not self._job or self._closed.is_set():
            return
        self._last_stream = 0.0
        self.convergence = None
        try:
            if self.compare_b is not None:
                self.plots.update(res, self.result_b)
                self.panel.table.content = compare_markdown(res, self.result_b)
            else:
                self.plots.update(res)
                self.panel.table.content = metrics_markdown(res, checking=res.status == "ok")
            self.scene.trails(res)
            self.panel.progress.value = 100.0
            self._status(status_line(res))
        finally:  # shown last (tests wait for it), kept even if a display update failed
            self.result, self._play_t = res, 0.0
        if res.status != "ok":
            self._notify(f"Run {res.status}", res.message, "yellow")
            return
        self._check = Job(self, "check", res.scenario, self._on_check, on_error=self._on_error,
                          remote=(simulate_accurate, (res.scenario,)))
        self.scheduler.submit(self._check)

    def _on_check(self, job: Job, fine: Result) -> None:
        res = self.result
        if job is not self._check or res is None or self._closed.is_set():
            return
        if fine.status != "ok":
            self.convergence = [{k: False for k in m} for m in res.metrics]
        else:
            self.convergence = compare(res.metrics, fine.metrics, res.scenario.dt)
        if self.compare_b is None:  # in compare mode the table compares A with B
            self.panel.table.content = metrics_markdown(res, convergence=self.convergence)

    def _on_error(self, job: Job, text: str) -> None:
        if job is self._long:
            self._long = None
            self._long_view.stopped("error: " + text.strip().splitlines()[-1])
            return
        if job is not self._job and job is not self._check and job is not self._job_b:
            return
        self._status("error inside the simulation; see the notification")
        self._notify("Simulation error", text.strip().splitlines()[-1], "red")

    # ---- playback (animation thread) ----------------------------------------------------
    def _animate(self) -> None:
        """Send a pose every 1/FPS s of wall time: waits until the next frame's deadline, so the
        time a frame takes to send does not lower the rate (a late frame is not made up)."""
        last = time.perf_counter()
        deadline = last
        while True:
            deadline = max(deadline + 1.0 / FPS, time.perf_counter())
            if self._closed.wait(max(0.0, deadline - time.perf_counter())):
                return
            now = time.perf_counter()
            res, wall_dt, last = self.result, now - last, now
            if res is None or len(res.t) == 0 or not self.panel.playing.value:
                continue
            t = self._play_t + wall_dt * self.panel.speed.value
            if t > res.t_end:
                t = 0.0 if self.panel.loop.value else res.t_end
            self._play_t = t
            try:
                self._pose(res, t)
                with self._silently():
                    self.panel.time.value = round(t, 2)
            except Exception as exc:  # a disconnecting client must not kill the loop
                self._status(f"animation: {exc}")

    def _pose(self, res: Result, t: float) -> None:
        if res.scenario.robot != self.scene.robot:
            return
        k = min(int(round(t / res.scenario.dt)), len(res.t) - 1)
        b = self.result_b
        q_b = b.q[min(k, len(b.t) - 1)] if b is not None and len(b.t) and b.scenario.robot == res.scenario.robot else None
        self.scene.pose(res.q[k], res.q_ref[k], q_b)
        self.frames_sent += 1

    def _scrub(self) -> None:
        if self._muted() or self.result is None:
            return
        self._play_t = float(self.panel.time.value)
        self._pose(self.result, self._play_t)

    # ---- helpers -------------------------------------------------------------------------
    @contextlib.contextmanager
    def _silently(self):
        """Set controls from Python without their callbacks starting runs (this thread only)."""
        self._quiet.depth = getattr(self._quiet, "depth", 0) + 1
        try:
            yield
        finally:
            self._quiet.depth -= 1

    def _muted(self) -> bool:
        return getattr(self._quiet, "depth", 0) > 0

    def _status(self, text: str) -> None:
        self.panel.status.content = f"**Status:** {text}"

    def _notify(self, title: str, body: str, color: str) -> None:
        notify = getattr(self.target, "add_notification", None)
        if notify is not None:
            notify(title, body, color=color, auto_close_seconds=8.0)

    def _download(self, event: Any, kind: str) -> None:
        res = self.result
        client = getattr(event, "client", None) or self.target
        if res is None or not hasattr(client, "send_file_download"):
            return
        name = f"tsmc_{res.scenario.robot}_{res.scenario.controller}"
        if kind == "csv":
            client.send_file_download(name + ".csv", to_csv(res).encode())
        else:
            client.send_file_download(name + ".json", to_json(res).encode())

    # ---- presets and notes --------------------------------------------------------------
    def _save_preset(self, event: Any) -> None:
        client = getattr(event, "client", None) or self.target
        if self._wanted is not None and hasattr(client, "send_file_download"):
            client.send_file_download(f"tsmc_preset_{self._wanted.robot}.json", to_preset_json(self._wanted).encode())

    def _load_preset(self, content: bytes) -> None:
        self._load(from_preset_json, content)

    def _load_code(self, code: str) -> None:
        self._load(decode, code)

    def _load(self, parse: Callable[[Any], Scenario], payload: Any) -> None:
        """Apply the scenario ``parse(payload)``, or say why it is not a preset."""
        try:
            sc = parse(payload)
        except ValueError as exc:
            self._status(f"preset not loaded: {exc}")
            self._notify("Preset not loaded", str(exc), "red")
            return
        self.apply(sc)

    def _share(self) -> None:
        if self._wanted is None:
            return
        code = encode(self._wanted)
        self.panel.code.value = code
        link = share_link(self.host, code)
        self.panel.share_text.content = f"Open this case: [{link[:48]}…]({link})\n\nor paste the preset code below."

    def _try_note(self, index: int) -> None:
        robot = self.scene.robot or "planar_rr"
        items = notes(robot)
        if index < len(items):
            self.apply(items[index].tried)

    def close(self) -> None:
        self._closed.set()
        self.scheduler.cancel(self)
        if self._own_scheduler:
            self.scheduler.close()
        self._animator.join(5.0)
        try:
            self.scene.clear()
        except Exception:  # the client may already be gone
            pass

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Block until the newest submitted run has finished (tests and benchmarks)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            res = self.result
            if not self.scheduler.busy(self) and res is not None and res.scenario == self._wanted:
                return True
            time.sleep(0.01)
        return False

    def wait_checked(self, timeout: float = 60.0) -> bool:
        """Block until the dt/2 check of the newest result is in (tests)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.wait_idle(max(0.0, end - time.monotonic())) and self.convergence is not None:
                return True
            time.sleep(0.01)
        return False


