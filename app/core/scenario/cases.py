"""Named cases and textbook forms of a :class:`~app.core.scenario.definition.Scenario`: the paper's
preset and the opening case of each robot, the noise as one level, a controller switched in its
textbook form and said in words.
"""
from __future__ import annotations

import dataclasses

from ..control.laws import CONTROLLERS
from ..model.robots import check_robot_name, robot_spec
from .definition import Scenario
from .rules import Vector, choice, nonneg

CONTROLLER_FIELDS: dict[str, tuple[str, ...]] = {  # the scenario fields each controller reads
    "tsm": ("beta", "k1", "k2", "gamma", "rho"),
    "tsm_discontinuous": ("beta", "k1", "k2", "gamma", "switching", "boundary"),
    "smc": ("lam", "k1", "k2", "switching", "boundary"),
    "ctc": ("kp", "kd"),
    "sta": ("lam", "sta_alpha", "sta_beta"),
}


def paper_scenario(robot: str) -> Scenario:
    """The preset of ``robot``. For the paper's robots, the paper's case (§4.1.1 or §4.2.1): its
    gains, u = 1 (eq. 17 or 19), band-limited noise P = 0.1 with Ts = 0.1 s, 10 s, continuous
    TSM, printed β convention. For the other arms, their ``preset`` in ``robot.json`` (noise power
    scaled to each arm's torques, see that file)."""
    preset = robot_spec(check_robot_name(robot)).paper
    return Scenario(robot=robot, uncertainty=1.0, surface=preset.get("surface", "printed"))


def opening_scenario(robot: str) -> Scenario:
    """The case the app opens on for ``robot``: its ``opening`` preset in ``robot.json`` (the
    paper's robots: gains tuned so that every joint converges in finite time at the paper's
    uncertainty and noise, the reason in ``opening.why``), else the paper's or the arm's preset."""
    spec = robot_spec(check_robot_name(robot))
    opening = {k: v for k, v in spec.raw.get("opening", {}).items() if k not in ("why", "short")}
    return dataclasses.replace(paper_scenario(robot), **opening)


def preset_noise(robot: str) -> Vector:
    """The noise power P per joint of ``robot``'s preset (N²·m²·s)."""
    return paper_scenario(robot).noise_power  # type: ignore[return-value]


def noise_level(sc: Scenario) -> float:
    """The scenario's noise as a multiple of its robot preset's (0 = off, 1 = the preset's P):
    one number for a slider, whatever the per-joint scaling (the largest ratio over the joints)."""
    ratios = [p / q for p, q in zip(sc.noise_power, preset_noise(sc.robot)) if q > 0]  # type: ignore[arg-type]
    return max(ratios) if ratios else 0.0


def with_noise_level(sc: Scenario, level: float) -> Scenario:
    """``sc`` with the preset's per-joint noise power times ``level`` (≥ 0)."""
    level = nonneg("noise level", level)
    return dataclasses.replace(sc, noise_power=tuple(level * q for q in preset_noise(sc.robot)))


def switch_controller(sc: Scenario, controller: str) -> Scenario:
    """``sc`` with ``controller`` in its textbook form; the other gains are kept:

    * ``tsm_discontinuous``: sign switching and k1 = 0, i.e. reaching law (10) σ̇ = −k·sign(σ)
      with k = k2 and torque (11); the boundary layer sat(σ/Δ) and a k1σ term are options the
      user turns on afterwards;
    * ``tsm``: eq. (12) needs k1 > 0, so joints with k1 = 0 get the preset's k1;
    * ``smc``: the boundary layer sat(s/Δ) (a textbook SMC with sign chatters);
    * ``sta``, ``ctc``: nothing to set (the super-twisting law is continuous as it stands: its
      sign acts on ż only, and it reads λ, α, β alone).
    """
    choice("controller", controller, tuple(CONTROLLERS))
    if controller == "tsm_discontinuous":
        return dataclasses.replace(sc, controller=controller, switching="sign", k1=0.0)
    if controller == "tsm":
        preset = robot_spec(sc.robot).paper["k1"]
        k1 = tuple(p if k == 0.0 else k for k, p in zip(sc.k1, preset))  # type: ignore[arg-type]
        return dataclasses.replace(sc, controller=controller, k1=k1)
    if controller == "smc":
        return dataclasses.replace(sc, controller=controller, switching="sat")
    return dataclasses.replace(sc, controller=controller)


def arm_name(robot: str) -> str:
    """The arm ``robot`` (a name of ROBOT_NAMES) as a menu names it ("2-link planar (§4.1)")."""
    return robot_spec(robot).short


def controller_label(sc: Scenario) -> str:
    """What the scenario's controller is, in words that hold for its settings (e.g. the
    discontinuous TSM is "eq. 10-11" only with sign switching and k1 = 0)."""
    if sc.controller == "tsm":
        return "continuous TSM (eq. 12-13)"
    layer = f"boundary layer sat(σ/Δ), Δ = {sc.boundary:g}"
    if sc.controller == "tsm_discontinuous":
        if sc.switching == "sat":
            return f"TSM with {layer} (eq. 11, sign → sat)"
        extra = "" if all(k == 0.0 for k in sc.k1) else " + k1σ"  # type: ignore[union-attr]
        return f"discontinuous TSM (eq. 10-11{extra})"
    if sc.controller == "sta":
        return "super-twisting (STA) on s = ė + λe"
    if sc.controller == "smc":
        return "conventional SMC, " + ("sign" if sc.switching == "sign" else layer.replace("σ", "s"))
    return "computed torque PD"


def describe(sc: Scenario) -> str:
    """The controller side of a scenario in a few words: the law, β's reading, the control and the
    gains ("continuous TSM (eq. 12-13), β read as 1/β, continuous: β = 15, k1 = 5, ...")."""
    control = "continuous" if sc.control == "continuous" else f"{sc.control:g} Hz"
    surface = f", {beta_reading(sc)}" if sc.controller.startswith("tsm") else ""
    return f"{controller_label(sc)}{surface}, {control}: {gains_text(sc)}"


def beta_reading(sc: Scenario) -> str:
    """How the TSM surface reads β: "β read as printed" (σ = e + β·sig(ė)^γ) or "β read as 1/β"."""
    return f"β read as {'printed' if sc.surface == 'printed' else '1/β'}"


def gains_text(sc: Scenario) -> str:
    """The gains the scenario's controller reads ("β = 15, k1 = 5, k2 = 30, γ = 1.22, ρ = 0.4")."""
    return {
        "tsm": f"β = {_v(sc.beta)}, k1 = {_v(sc.k1)}, k2 = {_v(sc.k2)}, γ = {sc.gamma:.3g}, ρ = {sc.rho:.3g}",
        "tsm_discontinuous": f"β = {_v(sc.beta)}, k1 = {_v(sc.k1)}, k2 = {_v(sc.k2)}",
        "smc": f"λ = {_v(sc.lam)}, k1 = {_v(sc.k1)}, k2 = {_v(sc.k2)}",
        "ctc": f"kp = {_v(sc.kp)}, kd = {_v(sc.kd)}",
        "sta": f"λ = {_v(sc.lam)}, α = {_v(sc.sta_alpha)}, β = {_v(sc.sta_beta)}",
    }[sc.controller]


def _v(values: tuple[float, ...]) -> str:
    """A per-joint gain: one number if every joint has it, else the list (3 significant digits)."""
    if len(set(values)) == 1:
        return f"{values[0]:.3g}"
    return "(" + ", ".join(f"{x:.3g}" for x in values) + ")"
