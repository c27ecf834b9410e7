"""The left column of a tab: what the app is, the lessons, and every control of the scenario.

Shows: a header (the paper's title, the arm, "move a gain; plots and table follow"), the line
that says which case is open and why (with the paper's own gains one click away), then the
folders robot & controller, gains (one set for every joint, or per joint), situation (model
error, noise, actuators, sensing), compare, and presets / downloads. Calls the core only to
read labels and presets; it computes nothing.

Controls ↔ scenario: :meth:`Controls.show` sets every control from a scenario and remembers it;
:meth:`Controls.read` returns that scenario with the fields whose controls the user changed —
so a preset's fields the panel does not show (dt, q0, band, λ per joint, …) never revert, and a
value outside a slider's range is refused, not clamped into a run without saying so.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable

from ...core import CONTROLLER_FIELDS, CONTROLLERS, ROBOT_NAMES, Scenario, noise_level, preset_noise, robot_spec
from ..views.boxes import add_whole, box_script, whole
from ..views.readout import readout_script
from .spotlight import open_tab_html, spotlight_html
from ..views.callbacks import on

MAX_DOF = 7
LINKED_BY_DEFAULT = 3  # arms with more joints open with one set of gains for all joints
RATES = ("continuous", "1000 Hz", "500 Hz", "200 Hz", "100 Hz", "50 Hz")
# The menus' texts are short enough for a dropdown on a projector at 1280x720 (≈ 180 px of text:
# tests/test_browser.py measures every option); the case line under the panel says the rest
# (the robot's title, the controller's full name, from the core).
ROBOT_MENU = {name: robot_spec(name).short for name in ROBOT_NAMES}
CONTROLLER_MENU = {"tsm": "TSM, continuous", "tsm_discontinuous": "TSM, discontinuous", "smc": "SMC, linear surface",
                   "ctc": "computed torque PD", "sta": "super-twisting"}
CONTROLLER_KEYS = {v: k for k, v in CONTROLLER_MENU.items()}
SURFACE_TITLES = {"inverse": "1/β: e + β⁻¹·sig(ė)^γ", "printed": "printed: e + β·sig(ė)^γ"}
PLANT_TITLES = {"true": "the true arm (+ u)", "nominal": "the nominal model"}
SWITCH_TITLES = {"sign": "sign(σ) (eq. 10)", "sat": "boundary layer sat(σ/Δ)"}
# B's effort in compare mode (app.core's EFFORTS, short enough for a dropdown on a projector): the
# transient peak first, since the peak at t = 0 is the initial error step in every case (issue 32)
EFFORT_MENU = {"as set": None, "equal transient peak": "peak", "equal peak incl. t = 0": "peak_all",
               "equal feedback RMS": "rms", "equal RMS τ": "rms_all"}
PAPER_TITLE = "Finite Time Continuous Terminal Sliding Mode Control for Trajectory Tracking of Robotic Manipulator"


def page_scripts() -> str:
    """The page's scripts of ours, carried by the stylesheet's element: the number boxes'
    (:mod:`app.ui.views.boxes`) and the plots' cursor readout (:mod:`app.ui.views.readout`)."""
    return box_script() + readout_script()


class Controls:
    """The handles of the left column and the map between them and a :class:`Scenario`."""

    def __init__(self, gui: Any):
        self.gui = gui
        self.base: Scenario | None = None  # the scenario the controls were last set from
        self._shown: dict[int, Any] = {}  # id(handle) -> the value show() put there
        self.notices: list[str] = []  # said once with the next run (e.g. a value clamped by the page)
        self.style = gui.add_html("")  # set_style(): the stylesheet, and the number boxes' script
        self.actions = gui.add_html("")  # open_tab(): what the page is asked to do (a script each time)
        self._css, self._nonce = "", 0  # (and spotlight(): the lesson's controls brought into view)
        self.header = gui.add_html(
            f'<div class="tsmc-header"><b>tsmc-lab</b> · <span title="{PAPER_TITLE}">finite-time continuous terminal '
            "sliding mode control of robot arms</span><br><b>Move a gain: the plots and the table on the right follow.</b></div>")
        self.case_line = gui.add_html("")
        # one row (a row more pushed β1 below a 720 px window): text size, and presenter mode
        self.text_size = gui.add_button_group("View", ("screen", "projector", "present"), hint="projector: text ≥ 16 px and "
                                              "thicker lines; present: for a lecture, the controls fold away, the 3D view takes "
                                              "half the window, the metric row and two plots large ('Back to the lab bench' in "
                                              "the results column brings the controls back)")
        self.paper_gains = gui.add_button("Load the paper's own gains", hint="The paper's preset for this robot (§4.1.1 / §4.2.1)")
        self.lesson_slot = gui.add_folder("Lessons", expand_by_default=True)
        with gui.add_folder("Robot & controller"):
            self.robot = gui.add_dropdown("Robot", tuple(ROBOT_MENU.values()), initial_value=ROBOT_MENU["planar_rr"],
                                          hint="; ".join(robot_spec(name).title for name in ROBOT_NAMES))
            self.controller = gui.add_dropdown("Controller", tuple(CONTROLLER_MENU.values()), initial_value=CONTROLLER_MENU["tsm"],
                                               hint="; ".join(CONTROLLERS.values()))
            self.surface = gui.add_dropdown("β read as", tuple(SURFACE_TITLES.values()), initial_value=SURFACE_TITLES["inverse"],
                                            hint="σ = e + β⁻¹·sig(ė)^γ or σ = e + β·sig(ė)^γ. The paper prints σ = e + β·sig(ė)^γ; its NTSM sources write β⁻¹ (docs/paper-notes.md, print error 3)")
            self.control = gui.add_dropdown("Control", RATES, initial_value="continuous",
                                            hint="continuous = the law inside every RK4 stage; a rate = sampled, zero-order hold (a real robot)")
            self.switching = gui.add_dropdown("Switching", tuple(SWITCH_TITLES.values()), initial_value=SWITCH_TITLES["sign"])
        with gui.add_folder("Gains"):
            self.linked = gui.add_checkbox("Same gains on every joint", False)
            self.beta_all = gui.add_slider("β (every joint)", 0.05, 50.0, 0.05, 15.0)
            self.k1_all = gui.add_slider("k1 (every joint)", 0.0, 100.0, 0.1, 5.0)
            self.k2_all = gui.add_slider("k2 (every joint)", 0.0, 400.0, 0.5, 30.0)
            self.beta = [gui.add_slider(f"β{j + 1}", 0.05, 50.0, 0.05, 15.0) for j in range(MAX_DOF)]
            self.k1 = [gui.add_slider(f"k1 joint {j + 1}", 0.0, 100.0, 0.1, 5.0) for j in range(MAX_DOF)]
            self.k2 = [gui.add_slider(f"k2 joint {j + 1}", 0.0, 400.0, 0.5, 30.0) for j in range(MAX_DOF)]
            # the step's digits: viser takes a box's digits from the initial value too, and the paper's
            # γ = 11/9 showed as 1.2222222 (the box shows 1.22, the run keeps 11/9 until γ is changed)
            self.gamma = gui.add_slider("γ (1 < γ < 2)", 1.01, 1.99, 0.01, 1.22, hint="the exponent of ė in σ; larger: a shorter sliding phase")
            self.rho = gui.add_slider("ρ (0 < ρ < 1)", 0.01, 0.99, 0.01, 0.4, hint="the exponent of σ in the reaching law (12); smaller: stronger near σ = 0")
            self.boundary = gui.add_slider("Boundary layer Δ", 0.001, 1.0, 0.001, 0.05, hint="sat(σ/Δ) when the switching is the boundary layer")
            self.lam = gui.add_slider("Slope λ (SMC, STA)", 0.1, 50.0, 0.1, 5.0, hint="the linear surface s = ė + λe of the SMC and the super-twisting law")
            self.sta_alpha = gui.add_slider("STA α", 0.0, 100.0, 0.5, 15.0,
                                            hint="super-twisting: v = −α·sig(s)^½ + z (rad^½/s^(3/2)); sufficient: α² ≥ 4L(β + L)/(β − L)")
            self.sta_beta = gui.add_slider("STA β", 0.0, 1000.0, 1.0, 110.0,
                                           hint="super-twisting: ż = −β·sign(s) (rad/s³); sufficient: β > L, the disturbance's rate")
            self.kp = gui.add_slider("CTC kp", 1.0, 1000.0, 1.0, 100.0)
            self.kd = gui.add_slider("CTC kd", 1.0, 100.0, 0.5, 20.0)
        with gui.add_folder("Situation: uncertainty, noise, actuators", expand_by_default=False):
            self.plant = gui.add_dropdown("Plant", tuple(PLANT_TITLES.values()), initial_value=PLANT_TITLES["true"],
                                          hint="the arm the controller drives: the true one (its masses differ from the "
                                               "controller's model, plus u), or exactly the controller's model")
            self.uncertainty = gui.add_slider("Uncertainty u", 0.0, 2.0, 0.05, 1.0, hint="0 = true parameters, 1 = the paper's bounds (eq. 17 / 19)")
            self.noise = gui.add_slider("Noise (× preset)", 0.0, 10.0, 0.1, 1.0,
                                        hint="Band-limited white noise on τ, variance P/Ts per joint; 1 = the preset's P (0.1 on the paper's arms), 0 = off")
            self.noise_ts = gui.add_slider("Noise sample time Ts (s)", 0.01, 0.5, 0.01, 0.1)
            self.seed = add_whole(gui, "Noise seed")  # 1.5 reaches read(), which refuses it (issue 24: it ran as 15)
            self.duration = gui.add_slider("Duration (s)", 1.0, 20.0, 0.5, 10.0)
            self.saturate = gui.add_checkbox("Torque limits (URDF effort)", False)
            self.friction = gui.add_checkbox("Joint friction (Corke)", False)
            self.q_noise = gui.add_slider("q measurement noise (rad)", 0.0, 0.01, 0.0001, 0.0, hint="sampled control only")
            self.filtered = gui.add_checkbox("q̇ from filtered difference", False, hint="sampled control only")
            self.cutoff = gui.add_slider("Filter cut-off (Hz)", 1.0, 500.0, 1.0, 50.0)
        with gui.add_folder("Compare A with B", expand_by_default=False):
            gui.add_markdown("A is the panel. **Freeze as B** keeps the current controller and gains as B, or pick a "
                             "controller for B; B runs in A's situation after every change (green arm, dashed curves).")
            self.freeze_b = gui.add_button("Freeze current as B")
            self.b_controller = gui.add_dropdown("B controller", ("—",) + tuple(CONTROLLER_MENU.values()), initial_value="—")
            self.effort = gui.add_dropdown("B's effort", tuple(EFFORT_MENU), initial_value="as set",
                                           hint="scale B's gains so it uses the same torque as A: better then means better at equal effort. "
                                                "Transient peak: the largest |τ| after the initial error step (the peak at t = 0 is that "
                                                "step in every case); feedback RMS: the RMS of τ less the nominal torque along the "
                                                "reference (the RMS of τ itself is mostly gravity)")
            self.compare_off = gui.add_button("Stop comparing", visible=False)
            self.b_summary = gui.add_markdown("")
        with gui.add_folder("Presets, sharing, downloads", expand_by_default=False):
            # here, not under the paper's gains: a row there pushes the β1 slider out of a 1280x720 window
            self.opening = gui.add_button("Back to the opening case", hint="This arm's case as the tab opened on it: every change, "
                                          "lesson and comparison undone (no reload needed)")
            self.save_preset = gui.add_button("Save preset (JSON)")
            self.load_preset = gui.add_upload_button("Load preset (JSON)", mime_type="application/json")
            self.share = gui.add_button("Share link", hint="A link that opens this exact case")
            self.share_text = gui.add_markdown("")
            self.code = gui.add_text("Preset code", "")
            self.apply_code = gui.add_button("Apply preset code")
            self.download_csv = gui.add_button("Download CSV (time series)")
            self.download_json = gui.add_button("Download JSON (scenario + metrics)")
            self.download_code = gui.add_button_group("Case as code", ("Python", "notebook"),
                                                      hint="download the case as a Python script (# %% cells) or a Jupyter "
                                                           "notebook: it runs this case with app.core and plots it")
        self.notes_folder = gui.add_folder("What to try", expand_by_default=False, visible=False)
        with self.notes_folder:
            self.notes = gui.add_markdown("")
            self.note_buttons = [gui.add_button(f"Try note {i + 1}") for i in range(6)]

    def set_style(self, css_html: str) -> None:
        """The page's stylesheet (:func:`app.ui.views.style.stylesheet`) and, in the same element (no
        row of its own), the script that gives a number box left with text that is not a number
        its value back (:mod:`app.ui.views.boxes`). A spotlight already shown is not shown again."""
        self._css = css_html
        self.style.content = self._css + page_scripts()

    def spotlight(self, fields: tuple[str, ...]) -> list[str]:
        """Bring the controls of ``fields`` (scenario fields) into view in the page and outline
        them (:mod:`app.ui.tab.spotlight`); the labels of those shown, the first one centred."""
        labels = self.labels_of(fields)
        self._nonce += 1
        self.style.content = self._css + page_scripts() + spotlight_html(labels, self._nonce)
        return labels

    def open_tab(self, name: str) -> None:
        """Open the results column's tab ``name`` in the page (:func:`app.ui.tab.spotlight.open_tab_html`)."""
        self._nonce += 1
        self.actions.content = open_tab_html(name, self._nonce)

    def labels_of(self, fields: tuple[str, ...]) -> list[str]:
        """The labels of the visible controls of ``fields`` ("beta" -> β1, β2 on the 2-link arm)."""
        handles = self.fields()
        return [h.label for name in fields for h in handles[name] if h.visible]

    # ---- which handles change a run ----------------------------------------------------
    def fields(self) -> dict[str, list[Any]]:
        """Scenario field -> the handles it is read from."""
        return {
            "controller": [self.controller], "surface": [self.surface], "control": [self.control],
            "switching": [self.switching], "beta": [self.beta_all, *self.beta], "k1": [self.k1_all, *self.k1],
            "k2": [self.k2_all, *self.k2], "gamma": [self.gamma], "rho": [self.rho], "boundary": [self.boundary],
            "lam": [self.lam], "sta_alpha": [self.sta_alpha], "sta_beta": [self.sta_beta], "kp": [self.kp], "kd": [self.kd],
            "plant": [self.plant], "uncertainty": [self.uncertainty],
            "noise_power": [self.noise], "noise_sample_time": [self.noise_ts], "seed": [self.seed],
            "duration": [self.duration], "saturate": [self.saturate], "friction": [self.friction],
            "q_noise": [self.q_noise], "velocity": [self.filtered], "velocity_cutoff": [self.cutoff],
        }

    def inputs(self) -> list[Any]:
        """Every handle whose change should start a new simulation (the robot has its own path)."""
        return [h for handles in self.fields().values() for h in handles]

    def on_change(self, callback: Callable[[Any], None]) -> None:
        for handle in self.inputs():
            on(handle, lambda event, h=handle: callback(h))
        on(self.linked, lambda _event: self.show_relevant())

    # ---- scenario -> controls ------------------------------------------------------------
    def robot_name(self) -> str:
        return {v: k for k, v in ROBOT_MENU.items()}[self.robot.value]

    def show(self, sc: Scenario, case: str = "") -> None:
        """Set every control from ``sc`` (the caller mutes the change callbacks) and remember it;
        ``case`` (HTML) is the line that says which case this is."""
        self.base = sc
        self.robot.value = ROBOT_MENU[sc.robot]
        if case:
            self.case_line.content = f'<div class="tsmc-note">{case}</div>'
        self.controller.value = CONTROLLER_MENU[sc.controller]
        self.surface.value = SURFACE_TITLES[sc.surface]
        self.control.value = "continuous" if sc.control == "continuous" else f"{sc.control:g} Hz"
        self.switching.value = SWITCH_TITLES[sc.switching]  # type: ignore[index]
        if sc.dof > LINKED_BY_DEFAULT and len({*sc.beta, }) == len({*sc.k1}) == len({*sc.k2}) == 1:  # type: ignore[arg-type]
            self.linked.value = True
        elif len({*sc.beta}) > 1 or len({*sc.k1}) > 1 or len({*sc.k2}) > 1:  # type: ignore[arg-type]
            self.linked.value = False
        for handle, value in self._values(sc):
            handle.value = value
        self._shown = {id(h): h.value for h in self.inputs()}
        self.show_relevant(sc)

    def _values(self, sc: Scenario) -> list[tuple[Any, Any]]:
        """(handle, value) for every numeric control and checkbox as :meth:`show` sets it from ``sc``."""
        n = sc.dof
        out: list[tuple[Any, Any]] = []
        for group, single, values in ((self.beta, self.beta_all, sc.beta), (self.k1, self.k1_all, sc.k1), (self.k2, self.k2_all, sc.k2)):
            out += [(h, _clip(h, values[j])) for j, h in enumerate(group[:n])]  # type: ignore[index]
            out.append((single, _clip(single, values[0])))  # type: ignore[index]
        out += [(self.gamma, sc.gamma), (self.rho, sc.rho), (self.boundary, sc.boundary)]
        out += [(self.lam, _clip(self.lam, sc.lam[0])), (self.kp, _clip(self.kp, sc.kp[0])), (self.kd, _clip(self.kd, sc.kd[0]))]  # type: ignore[index]
        out += [(self.sta_alpha, _clip(self.sta_alpha, sc.sta_alpha[0])), (self.sta_beta, _clip(self.sta_beta, sc.sta_beta[0]))]  # type: ignore[index]
        out += [(self.plant, PLANT_TITLES[sc.plant]), (self.uncertainty, _clip(self.uncertainty, sc.uncertainty)), (self.noise, _clip(self.noise, round(noise_level(sc), 6))),
                (self.noise_ts, _clip(self.noise_ts, sc.noise_sample_time)), (self.seed, float(min(sc.seed, 2**31 - 1))),
                (self.duration, _clip(self.duration, sc.duration)), (self.saturate, bool(sc.saturate)), (self.friction, sc.friction),
                (self.q_noise, _clip(self.q_noise, sc.q_noise)), (self.filtered, sc.velocity == "filtered"),
                (self.cutoff, _clip(self.cutoff, sc.velocity_cutoff))]
        return out

    def value_in(self, handle: Any, sc: Scenario) -> Any:
        """What ``handle`` shows for ``sc`` (None: a control :meth:`show` does not set from a value)."""
        return next((value for h, value in self._values(sc) if h is handle), None)

    def show_relevant(self, sc: Scenario | None = None) -> None:
        """Show the controls that ``sc`` (default: the last shown scenario) uses. Runs at every
        change: a handle is only touched when its visibility changes (viser's property setter
        costs ≈ 70 µs even for an unchanged value)."""
        sc = sc or self.base
        if sc is None:
            return
        used, n = CONTROLLER_FIELDS[sc.controller], sc.dof  # the fields the controller does not read are hidden
        linked = self.linked.value
        sampled = sc.control != "continuous"
        want = [(getattr(self, f"{name}_all"), name in used and linked) for name in ("beta", "k1", "k2")]
        want += [(h, name in used and j < n and not linked) for name in ("beta", "k1", "k2")
                 for j, h in enumerate(getattr(self, name))]
        want += [(getattr(self, name), name in used) for name in ("gamma", "rho", "lam", "kp", "kd", "sta_alpha", "sta_beta", "switching")]
        want += [(self.boundary, "boundary" in used and sc.switching == "sat"), (self.surface, "beta" in used),
                 (self.friction, robot_spec(sc.robot).friction is not None), (self.q_noise, sampled),
                 (self.filtered, sampled), (self.cutoff, sampled and sc.velocity == "filtered"),
                 (self.uncertainty, sc.plant == "true")]  # the controller's own model has no uncertainty
        for handle, visible in want:
            if handle.visible != visible:
                handle.visible = visible

    def show_notes(self, texts: list[str]) -> None:
        """The "what to try" notes of the arm (the 2-link arm: its lessons, and one note on the optimiser)."""
        self.notes_folder.visible = bool(texts)
        self.notes.content = "\n\n".join(f"**{i + 1}.** {t}" for i, t in enumerate(texts))
        for i, button in enumerate(self.note_buttons):
            button.visible = i < len(texts)

    # ---- controls -> scenario ------------------------------------------------------------
    def changed(self) -> set[str]:
        """The scenario fields whose controls differ from what :meth:`show` put there."""
        return {name for name, handles in self.fields().items() if any(h.value != self._shown.get(id(h)) for h in handles)}

    def read(self) -> Scenario:
        """The shown scenario with the user's changes; ``ValueError`` (naming the field) for a bad
        value, including one outside its slider's range."""
        assert self.base is not None
        base, n = self.base, self.base.dof
        self._check_ranges()
        out: dict[str, Any] = {}
        for name in self.changed():
            if name in ("beta", "k1", "k2"):
                single, group = getattr(self, f"{name}_all"), getattr(self, name)
                if self.linked.value and single.value != self._shown.get(id(single)):
                    out[name] = (float(single.value),) * n
                else:
                    out[name] = tuple(float(h.value) for h in group[:n])
            elif name == "controller":
                out[name] = CONTROLLER_KEYS[self.controller.value]
            elif name == "surface":
                out[name] = {v: k for k, v in SURFACE_TITLES.items()}[self.surface.value]
            elif name == "switching":
                out[name] = {v: k for k, v in SWITCH_TITLES.items()}[self.switching.value]
            elif name == "plant":
                out[name] = {v: k for k, v in PLANT_TITLES.items()}[self.plant.value]
            elif name == "control":
                out[name] = "continuous" if self.control.value == "continuous" else float(self.control.value.split()[0])
            elif name == "noise_power":
                out[name] = tuple(float(self.noise.value) * p for p in preset_noise(base.robot))
            elif name == "seed":
                out[name] = whole(self.seed.value, "seed")
            elif name == "velocity":
                out[name] = "filtered" if self.filtered.value else "exact"
            elif name in ("saturate", "friction"):
                out[name] = bool(getattr(self, name).value)
            else:
                handle = self.fields()[name][0]
                out[name] = float(handle.value)
        return dataclasses.replace(base, **out)

    def _check_ranges(self) -> None:
        for h in self.inputs():
            lo, hi = getattr(h, "min", None), getattr(h, "max", None)
            value = h.value
            if lo is None or hi is None or not isinstance(value, (int, float)) or isinstance(value, bool):
                continue
            if not math.isfinite(value):
                raise ValueError(f"{h.label}: {value!r} is not a number")
            if value > hi:
                raise ValueError(f"{h.label} is at most {hi:g} (got {value:g})")
            if value < lo:
                raise ValueError(f"{h.label} is at least {lo:g} (got {value:g})")



def _clip(handle: Any, value: float) -> float:
    """``value`` within the slider's range (a preset may lie beyond it; the scenario keeps it)."""
    lo, hi = getattr(handle, "min", None), getattr(handle, "max", None)
    if lo is None or hi is None:
        return value
    return min(max(float(value), lo), hi)
