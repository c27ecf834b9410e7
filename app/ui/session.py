"""One browser tab: its panel, 3D scene, plots, metrics table, worker and animation loop.

Threads: viser runs GUI callbacks in a pool; they only read the controls and call
``SimWorker.submit``. The worker thread streams partial results (≤ 4 plot updates/s) and the
final one; a generation number drops anything stale. A small animation thread poses the arm at
~30 frames/s from the newest finished result.
"""
from __future__ import annotations

import threading
import time
from typing import Any


from ..core import Result, Scenario, paper_scenario
from ..core.export import to_csv, to_json
from .panel import Panel
from .plots import Plots
from .scene import ArmScene
from .table import metrics_markdown, status_line
from .worker import SimWorker

FPS = 30.0
STREAM_PERIOD = 0.25  # s between streamed plot updates while a run is going


class Session:
    def __init__(self, target: Any, robot: str = "planar_rr"):
        self.target = target
        self.gui = target.gui
        self.panel = Panel(self.gui)
        self.plots = Plots(self.gui)
        self.scene = ArmScene(target)
        self.result: Result | None = None
        self.frames_sent = 0
        self.streamed = 0  # partial results pushed to the plots
        self._suspend = 0
        self._lock = threading.Lock()
        self._last_stream = 0.0
        self._play_t = 0.0
        self._closed = threading.Event()
        self.worker = SimWorker(self._on_progress, self._on_done, self._on_error)
        self._wire()
        self.apply(paper_scenario(robot))
        self._animator = threading.Thread(target=self._animate, name="animate", daemon=True)
        self._animator.start()

    # ---- wiring -------------------------------------------------------------------------
    def _wire(self) -> None:
        p = self.panel
        for handle in p.inputs():
            handle.on_update(lambda _event: self._changed())
        p.robot.on_update(lambda _event: None if self._suspend else self.apply(paper_scenario(p.robot_name())))
        p.reset.on_click(lambda _event: self.apply(paper_scenario(p.robot_name())))
        p.time.on_update(lambda _event: self._scrub())
        p.download_csv.on_click(lambda event: self._download(event, "csv"))
        p.download_json.on_click(lambda event: self._download(event, "json"))

    def apply(self, sc: Scenario) -> None:
        """Show ``sc`` in the panel (without one run per control) and run it."""
        with self._lock:
            self._suspend += 1
            try:
                self.panel.show(sc)
            finally:
                self._suspend -= 1
        if self.scene.robot != sc.robot:
            self.result = None  # the old arm's motion does not fit the new one
            self.scene.load(sc.robot)
            with self.panel.plots_folder:
                self.plots.build(sc.dof)
        self.worker.submit(sc)
        self._status(f"running {sc.robot}…")

    def _changed(self) -> None:
        if self._suspend:
            return
        try:
            sc = Scenario(**self.panel.scenario_kwargs())
        except ValueError as exc:  # the core names the field and its range
            self._status(f"not run: {exc}")
            self._notify("Invalid parameter", str(exc), "red")
            return
        self.panel.time.max = sc.duration
        self.worker.submit(sc)
        self._status("running…")

    # ---- worker callbacks (worker thread) -----------------------------------------------
    def _on_progress(self, generation: int, fraction: float, snapshot) -> None:
        self.panel.progress.value = 100.0 * fraction
        now = time.perf_counter()
        if now - self._last_stream >= STREAM_PERIOD or self._last_stream == 0.0:
            self._last_stream = now
            part = snapshot()
            if generation == self.worker.generation:
                self.plots.update(part)
                self.streamed += 1
                self._status(f"running: t = {part.t_end:.2f} s of {part.scenario.duration:g} s")

    def _on_done(self, generation: int, res: Result) -> None:
        if generation != self.worker.generation:
            return
        self._last_stream = 0.0
        self.plots.update(res)
        self.panel.table.content = metrics_markdown(res)
        self.scene.trails(res)
        self.panel.progress.value = 100.0
        self._status(status_line(res))
        self.result, self._play_t = res, 0.0
        if res.status != "ok":
            self._notify(f"Run {res.status}", res.message, "yellow")

    def _on_error(self, generation: int, text: str) -> None:
        self._status("error inside the simulation; see the notification")
        self._notify("Simulation error", text.strip().splitlines()[-1], "red")

    # ---- playback (animation thread) ----------------------------------------------------
    def _animate(self) -> None:
        last = time.perf_counter()
        while not self._closed.wait(1.0 / FPS):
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
                with self._lock:
                    self._suspend += 1
                    try:
                        self.panel.time.value = round(t, 2)
                    finally:
                        self._suspend -= 1
            except Exception as exc:  # a disconnecting client must not kill the loop
                self._status(f"animation: {exc}")

    def _pose(self, res: Result, t: float) -> None:
        if res.scenario.robot != self.scene.robot:
            return
        k = min(int(round(t / res.scenario.dt)), len(res.t) - 1)
        self.scene.pose(res.q[k], res.q_ref[k])
        self.frames_sent += 1

    def _scrub(self) -> None:
        if self._suspend or self.result is None:
            return
        self._play_t = float(self.panel.time.value)
        self._pose(self.result, self._play_t)

    # ---- helpers -------------------------------------------------------------------------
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

    def close(self) -> None:
        self._closed.set()
        self.worker.close()
        self._animator.join(2.0)
        try:
            self.scene.clear()
        except Exception:  # the client may already be gone
            pass

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Block until the newest submitted run has finished (tests and benchmarks)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            res = self.result
            if not self.worker.busy() and res is not None and res.scenario == self.worker.last_scenario:
                return True
            time.sleep(0.01)
        return False


