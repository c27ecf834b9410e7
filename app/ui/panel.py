"""The GUI panel of one session: every control, and the map between controls and a Scenario.

Controls never compute anything: :meth:`Panel.scenario_kwargs` reads them into the fields of
:class:`app.core.Scenario`, and the core validates. Per-joint sliders exist for 7 joints; those beyond
the robot's are hidden.
"""
from __future__ import annotations

from typing import Any

from ..core import CONTROLLERS, ROBOT_NAMES, Scenario, robot_spec
from ..core.scenario import noise_level, preset_noise

MAX_DOF = 7
MAX_NOTES = 6
RATES = ("continuous", "1000 Hz", "500 Hz", "200 Hz", "100 Hz", "50 Hz")
ROBOT_TITLES = {name: robot_spec(name).title for name in ROBOT_NAMES}
CONTROLLER_TITLES = {v: k for k, v in CONTROLLERS.items()}


class Panel:
    def __init__(self, gui: Any):
        self.gui = gui
        self.status = gui.add_markdown("**Status:** starting…")
        self.progress = gui.add_progress_bar(0.0, animated=False)
        tabs = gui.add_tab_group()
        self.tune_tab = tabs.add_tab("Tune")
        self.results_tab = tabs.add_tab("Results")
        self.map_tab = tabs.add_tab("Gain map")
        self.robust_tab = tabs.add_tab("Robustness")
        with self.tune_tab:
            with gui.add_folder("Robot & controller"):
                self.robot = gui.add_dropdown("Robot", tuple(ROBOT_TITLES.values()), initial_value=ROBOT_TITLES["planar_rr"])
                self.controller = gui.add_dropdown("Controller", tuple(CONTROLLERS.values()), initial_value=CONTROLLERS["tsm"])
                self.surface = gui.add_dropdown(
                    "β convention", ("printed", "inverse"), initial_value="printed",
                    hint="printed: σ = e + β·sig(ė)^γ (as in the paper); inverse: σ = e + β⁻¹·sig(ė)^γ",
                )
                self.control = gui.add_dropdown("Control", RATES, initial_value="continuous", hint="continuous = inside every RK4 stage; a rate = sampled, zero-order hold")
                self.reset = gui.add_button("Reset to paper", hint="Load the paper's preset for this robot")
            with gui.add_folder("Gains"):
                self.beta = [gui.add_slider(f"β{j + 1}", 0.05, 50.0, 0.05, 15.0) for j in range(MAX_DOF)]
                self.k1 = [gui.add_slider(f"k1 joint {j + 1}", 0.0, 100.0, 0.1, 5.0) for j in range(MAX_DOF)]
                self.k2 = [gui.add_slider(f"k2 joint {j + 1}", 0.0, 400.0, 0.5, 5.0) for j in range(MAX_DOF)]
                self.gamma = gui.add_slider("γ (1 < γ < 2)", 1.01, 1.99, 0.01, 11 / 9)
                self.rho = gui.add_slider("ρ (0 < ρ < 1)", 0.01, 0.99, 0.01, 0.4)
                self.boundary = gui.add_slider("Boundary layer Δ", 0.001, 1.0, 0.001, 0.05, hint="sat(σ/Δ): discontinuous TSM and SMC")
                self.lam = gui.add_slider("SMC slope λ", 0.1, 50.0, 0.1, 5.0, hint="Conventional SMC surface s = ė + λe")
                self.kp = gui.add_slider("CTC kp", 1.0, 1000.0, 1.0, 100.0)
                self.kd = gui.add_slider("CTC kd", 1.0, 100.0, 0.5, 20.0)
            with gui.add_folder("Compare A vs B", expand_by_default=False):
                self.compare_help = gui.add_markdown(
                    "A is what the panel shows. **Freeze as B** keeps the current controller and gains as B; "
                    "or pick a controller for B. B then runs in A's situation (robot, uncertainty, noise, seed, "
                    "horizon) after every change: green ghost, dashed curves, a B column in the table."
                )
                self.freeze_b = gui.add_button("Freeze current as B")
                self.b_controller = gui.add_dropdown("B controller", ("—",) + tuple(CONTROLLERS.values()), initial_value="—")
                self.compare_off = gui.add_button("Stop comparing", visible=False)
                self.b_summary = gui.add_markdown("")
            with gui.add_folder("Uncertainty & noise"):
                self.uncertainty = gui.add_slider("Uncertainty u", 0.0, 2.0, 0.05, 1.0, hint="0 = true parameters, 1 = the paper's bounds (eq. 17 / 19)")
                self.noise_power = gui.add_slider("Noise (× preset)", 0.0, 10.0, 0.1, 1.0,
                                                  hint="Band-limited white noise on τ, variance P/Ts per joint; 1 = the preset's P (0.1 on the paper's arms), 0 = off")
                self.noise_ts = gui.add_slider("Noise sample time Ts (s)", 0.01, 0.5, 0.01, 0.1)
                self.seed = gui.add_number("Noise seed", 0, min=0, max=2**31 - 1, step=1)
                self.duration = gui.add_slider("Duration (s)", 1.0, 20.0, 0.5, 10.0)
            with gui.add_folder("Playback"):
                self.playing = gui.add_checkbox("Play", True)
                self.loop = gui.add_checkbox("Loop", True)
                self.speed = gui.add_slider("Speed", 0.1, 4.0, 0.1, 1.0)
                self.time = gui.add_slider("Time (s)", 0.0, 10.0, 0.01, 0.0)
            with gui.add_folder("What to try", expand_by_default=False):
                self.notes = gui.add_markdown("")
                self.note_buttons = [gui.add_button(f"Try note {i + 1}") for i in range(MAX_NOTES)]
            with gui.add_folder("Presets & sharing", expand_by_default=False):
                self.save_preset = gui.add_button("Save preset (JSON)")
                self.load_preset = gui.add_upload_button("Load preset (JSON)", mime_type="application/json")
                self.share = gui.add_button("Share link", hint="A link that opens this exact case")
                self.share_text = gui.add_markdown("")
                self.code = gui.add_text("Preset code", "")
                self.apply_code = gui.add_button("Apply preset code")
            with gui.add_folder("Download", expand_by_default=False):
                self.download_csv = gui.add_button("Download CSV (time series)")
                self.download_json = gui.add_button("Download JSON (scenario + metrics)")
        with self.results_tab:
            self.table = gui.add_markdown("")
            self.plots_folder = gui.add_folder("Plots", expand_by_default=True)

    # which gain controls each controller reads (the others are hidden)
    RELEVANT = {
        "tsm": ("beta", "k1", "k2", "gamma", "rho"),
        "tsm_discontinuous": ("beta", "k1", "k2", "gamma", "boundary"),
        "smc": ("lam", "k1", "k2", "boundary"),
        "ctc": ("kp", "kd"),
    }

    def show_relevant(self, controller: str, dof: int) -> None:
        """Show the gain controls that ``controller`` uses, for ``dof`` joints."""
        used = self.RELEVANT[controller]
        for name in ("beta", "k1", "k2"):
            for j, h in enumerate(getattr(self, name)):
                h.visible = name in used and j < dof
        for name in ("gamma", "rho", "boundary", "lam", "kp", "kd"):
            getattr(self, name).visible = name in used
        self.surface.visible = "beta" in used

    def show_notes(self, texts: list[str]) -> None:
        """The "what to try" notes of the current preset, one button each."""
        self.notes.content = "\n\n".join(f"**{i + 1}.** {t}" for i, t in enumerate(texts)) or "No notes for this robot."
        for i, button in enumerate(self.note_buttons):
            button.visible = i < len(texts)

    def inputs(self) -> list[Any]:
        """Every handle whose change should start a new simulation."""
        return [
            self.controller, self.surface, self.control, *self.beta, *self.k1, *self.k2, self.gamma, self.rho,
            self.boundary, self.lam, self.kp, self.kd, self.uncertainty, self.noise_power, self.noise_ts,
            self.seed, self.duration,
        ]

    def robot_name(self) -> str:
        return {v: k for k, v in ROBOT_TITLES.items()}[self.robot.value]

    def scenario_kwargs(self) -> dict[str, Any]:
        n = robot_spec(self.robot_name()).dof
        control = self.control.value
        return dict(
            robot=self.robot_name(),
            controller=CONTROLLER_TITLES[self.controller.value],
            surface=self.surface.value,
            beta=[h.value for h in self.beta[:n]],
            k1=[h.value for h in self.k1[:n]],
            k2=[h.value for h in self.k2[:n]],
            gamma=self.gamma.value,
            rho=self.rho.value,
            boundary=self.boundary.value,
            lam=self.lam.value,
            kp=self.kp.value,
            kd=self.kd.value,
            uncertainty=self.uncertainty.value,
            noise_power=tuple(self.noise_power.value * p for p in preset_noise(self.robot_name())),
            noise_sample_time=self.noise_ts.value,
            seed=int(self.seed.value),
            duration=self.duration.value,
            control="continuous" if control == "continuous" else float(control.split()[0]),
        )

    def show(self, sc: Scenario) -> None:
        """Set every control from ``sc`` (the caller suppresses the change callbacks)."""
        n = sc.dof
        self.robot.value = ROBOT_TITLES[sc.robot]
        self.controller.value = CONTROLLERS[sc.controller]
        self.surface.value = sc.surface
        self.control.value = "continuous" if sc.control == "continuous" else f"{sc.control:g} Hz"
        for group, values in ((self.beta, sc.beta), (self.k1, sc.k1), (self.k2, sc.k2)):
            for j, h in enumerate(group[:n]):
                h.value = values[j]
        self.show_relevant(sc.controller, n)
        self.gamma.value, self.rho.value, self.boundary.value = sc.gamma, sc.rho, sc.boundary
        self.lam.value, self.kp.value, self.kd.value = sc.lam[0], sc.kp[0], sc.kd[0]
        self.uncertainty.value, self.noise_power.value = sc.uncertainty, noise_level(sc)
        self.noise_ts.value, self.seed.value, self.duration.value = sc.noise_sample_time, sc.seed, sc.duration
        self.time.max = sc.duration
