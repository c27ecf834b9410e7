"""A simulation scenario: robot, controller, gains, uncertainty, noise, actuators and numerics.

:class:`Scenario` is a frozen dataclass; change it with ``dataclasses.replace`` (which
re-validates). Per-joint fields accept a scalar (used for every joint) or a sequence of
length ``dof``; ``None`` takes the robot's default. Every rule below raises ``ValueError``
whose message starts with the field's name and states the allowed range.

Units: β per the surface convention (σ = e + β·sig(ė)^γ for ``printed``, e + β⁻¹·sig(ė)^γ for
``inverse``), k1 in 1/s, k2 in rad^(1−ρ)/s, λ in 1/s, kp in 1/s², kd in 1/s, boundary Δ in the
units of σ, noise power P in N²·m²·s (per joint: the other arms' presets scale it to each
joint's torques), ``q_noise`` in rad, times in s, ``control`` and
``velocity_cutoff`` in Hz.

**Work budget.** A run may take at most :data:`MAX_WORK` joint-steps (duration/dt × joints: 10 s
at dt = 1 ms is 2·10⁴ on the 2-link arm, 7·10⁴ on the Panda), so that no scenario — from the
panel, a preset file or a share link — can ask for more memory or time than a classroom server
has (a run's records take ≈ 100 bytes per joint-step). The noise sample time must be a whole
multiple of dt (so the noise is at most one sample per step), seeds are in [0, 2⁶³).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, dataclass, fields
from typing import Any

from .controllers import CONTROLLERS
from .dynamics import UNCERTAIN
from .robots import ROBOT_NAMES, check_robot_name, robot_spec

SURFACES = ("printed", "inverse")
SWITCHINGS = ("sat", "sign")
PLANTS = ("true", "nominal")
VELOCITIES = ("exact", "filtered")
MAX_WORK = 1_000_000  # joint-steps of one run (duration/dt × dof)
MAX_DURATION = 600.0
MAX_SEED = 2**63  # seeds are in [0, MAX_SEED)
# the switching function each controller uses unless told otherwise (see :func:`switch_controller`)
DEFAULT_SWITCHING = {"tsm_discontinuous": "sign", "smc": "sat"}

Vector = tuple[float, ...]


@dataclass(frozen=True)
class Scenario:
    robot: str = "planar_rr"
    controller: str = "tsm"
    beta: Vector | float | None = None  # default: the paper's β
    gamma: float | None = None  # default: the paper's 11/9; 1 < γ < 2
    k1: Vector | float | None = None  # default: the paper's k1
    k2: Vector | float | None = None  # default: the paper's k2
    rho: float | None = None  # default: the paper's 2/5; 0 < ρ < 1
    surface: str = "printed"
    switching: str | None = None  # sign(σ) or sat(σ/Δ); default: DEFAULT_SWITCHING of the controller
    boundary: float = 0.05  # Δ of sat(σ/Δ)
    lam: Vector | float | None = 5.0  # SMC surface slope λ
    kp: Vector | float | None = 100.0  # computed torque
    kd: Vector | float | None = 20.0
    uncertainty: float = 1.0  # u: 0 = true parameters, 1 = the paper's bounds (17)/(19)
    plant: str = "true"  # "true": true parameters + uncertainty; "nominal": no model mismatch
    uncertainty_mix: Vector | None = None  # per uncertain parameter, in [0, 1]: how far to its bound
    friction: bool = False  # the robot's joint friction in the plant (robots with a friction model)
    saturate: bool | None = None  # clip τ at the URDF effort limits; default: the robot's "saturate"
    noise_power: Vector | float | None = None  # P per joint; 0 = off; default: the robot preset's
    noise_sample_time: float | None = None  # Ts, a whole multiple of dt; default: the preset's
    seed: int = 0
    duration: float = 10.0
    dt: float = 1e-3  # RK4 step
    control: str | float = "continuous"  # or a sample rate in Hz (zero-order hold)
    q_noise: float = 0.0  # std of the joint-angle measurement noise, rad (sampled control only)
    velocity: str = "exact"  # the controller's q̇: exact, or "filtered" difference of measured q (sampled)
    velocity_cutoff: float = 50.0  # cut-off of the filtered derivative, Hz
    q0: Vector | None = None  # default: the paper's initial state
    v0: Vector | None = None
    band: float = 0.01  # convergence band of t_sigma and t_e

    def __post_init__(self) -> None:
        set_ = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731 (frozen)
        set_("robot", check_robot_name(self.robot))
        spec = robot_spec(self.robot)
        n = spec.dof
        _choice("controller", self.controller, tuple(CONTROLLERS))
        _choice("surface", self.surface, SURFACES)
        if self.switching is None:
            set_("switching", DEFAULT_SWITCHING.get(self.controller, "sat"))
        _choice("switching", self.switching, SWITCHINGS)
        _choice("plant", self.plant, PLANTS)
        _choice("velocity", self.velocity, VELOCITIES)
        paper = spec.paper
        set_("beta", _vector("beta", paper["beta"] if self.beta is None else self.beta, n, low=0.0, strict=True))
        set_("k1", _vector("k1", paper["k1"] if self.k1 is None else self.k1, n, low=0.0))
        set_("k2", _vector("k2", paper["k2"] if self.k2 is None else self.k2, n, low=0.0))
        set_("lam", _vector("lam", 5.0 if self.lam is None else self.lam, n, low=0.0))
        set_("kp", _vector("kp", 100.0 if self.kp is None else self.kp, n, low=0.0))
        set_("kd", _vector("kd", 20.0 if self.kd is None else self.kd, n, low=0.0, strict=True))
        set_("gamma", _open("gamma", paper["gamma"] if self.gamma is None else self.gamma, 1.0, 2.0))
        set_("rho", _open("rho", paper["rho"] if self.rho is None else self.rho, 0.0, 1.0))
        set_("boundary", _positive("boundary", self.boundary))
        set_("uncertainty", _nonneg("uncertainty", self.uncertainty))
        if self.uncertainty_mix is not None:
            names = UNCERTAIN[spec.uncertainty["kind"]]
            mix = _vector("uncertainty_mix", self.uncertainty_mix, len(names), low=0.0)
            if any(x > 1.0 for x in mix):
                raise ValueError(f"uncertainty_mix: every entry must be in [0, 1] ({', '.join(names)}), got {list(mix)}")
            set_("uncertainty_mix", mix)
        set_("friction", _flag("friction", self.friction))
        if self.friction and spec.friction is None:
            with_friction = ", ".join(name for name in ROBOT_NAMES if robot_spec(name).friction is not None)
            raise ValueError(f"friction: {self.robot} has no friction model (robots with one: {with_friction})")
        set_("saturate", spec.saturate if self.saturate is None else _flag("saturate", self.saturate))
        duration = _positive("duration", self.duration)
        if duration > MAX_DURATION:
            raise ValueError(f"duration: must be in (0, {MAX_DURATION:g}] s, got {duration!r}")
        set_("duration", duration)
        dt = _positive("dt", self.dt)
        if dt > duration:
            raise ValueError(f"dt: must be in (0, duration] = (0, {duration:g}] s, got {dt!r}")
        work = duration / dt * n
        if work > MAX_WORK:
            raise ValueError(
                f"duration: duration/dt × joints = {duration:g}/{dt:g} × {n} = {work:.3g} joint-steps exceeds the budget of "
                f"{MAX_WORK:.0e} (at dt = {dt:g} s this robot allows at most {MAX_WORK * dt / n:g} s); shorten the run or raise dt"
            )
        set_("dt", dt)
        preset_power = paper.get("noise_power", 0.1)
        set_("noise_power", _vector("noise_power", preset_power if self.noise_power is None else self.noise_power, n, low=0.0))
        ts = _positive("noise_sample_time", float(paper.get("noise_sample_time", 0.1)) if self.noise_sample_time is None
                       else self.noise_sample_time)
        ratio = ts / dt
        if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * ratio:
            raise ValueError(f"noise_sample_time: must be a whole multiple of dt = {dt:g} s (the noise is held over whole steps), got {ts!r}")
        set_("noise_sample_time", ts)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < MAX_SEED:
            raise ValueError(f"seed: must be an integer in [0, 2**63), got {self.seed!r}")
        set_("control", _control(self.control, dt))
        set_("q_noise", _nonneg("q_noise", self.q_noise))
        set_("velocity_cutoff", _positive("velocity_cutoff", self.velocity_cutoff))
        if self.control == "continuous" and (self.q_noise > 0.0 or self.velocity == "filtered"):
            name = "q_noise" if self.q_noise > 0.0 else "velocity"
            raise ValueError(f"{name}: measurement noise and a filtered velocity need a sampled controller (control = a rate in Hz)")
        set_("q0", _vector("q0", spec.q0 if self.q0 is None else self.q0, n))
        set_("v0", _vector("v0", spec.v0 if self.v0 is None else self.v0, n))
        set_("band", _positive("band", self.band))

    @property
    def dof(self) -> int:
        return len(self.beta)  # type: ignore[arg-type]

    @property
    def hold_steps(self) -> int:
        """Integrator steps per controller sample (1 in continuous mode)."""
        if self.control == "continuous":
            return 1
        return int(round(1.0 / (float(self.control) * self.dt)))

    @property
    def b(self) -> Vector:
        """The surface coefficient actually used: β (printed) or 1/β (inverse)."""
        beta: Vector = self.beta  # type: ignore[assignment]
        return beta if self.surface == "printed" else tuple(1.0 / x for x in beta)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (tuples become lists); :meth:`from_dict` reads it back."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Scenario":
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"{unknown[0]}: not a scenario field; fields are {', '.join(sorted(known))}")
        return cls(**data)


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
    level = _nonneg("noise level", level)
    return dataclasses.replace(sc, noise_power=tuple(level * q for q in preset_noise(sc.robot)))


def switch_controller(sc: Scenario, controller: str) -> Scenario:
    """``sc`` with ``controller`` in its textbook form; the other gains are kept:

    * ``tsm_discontinuous``: sign switching and k1 = 0, i.e. reaching law (10) σ̇ = −k·sign(σ)
      with k = k2 and torque (11); the boundary layer sat(σ/Δ) and a k1σ term are options the
      user turns on afterwards;
    * ``tsm``: eq. (12) needs k1 > 0, so joints with k1 = 0 get the preset's k1;
    * ``smc``: the boundary layer sat(s/Δ) (a textbook SMC with sign chatters);
    * ``ctc``: nothing to set.
    """
    _choice("controller", controller, tuple(CONTROLLERS))
    if controller == "tsm_discontinuous":
        return dataclasses.replace(sc, controller=controller, switching="sign", k1=0.0)
    if controller == "tsm":
        preset = robot_spec(sc.robot).paper["k1"]
        k1 = tuple(p if k == 0.0 else k for k, p in zip(sc.k1, preset))  # type: ignore[arg-type]
        return dataclasses.replace(sc, controller=controller, k1=k1)
    if controller == "smc":
        return dataclasses.replace(sc, controller=controller, switching="sat")
    return dataclasses.replace(sc, controller=controller)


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
    if sc.controller == "smc":
        return "conventional SMC, " + ("sign" if sc.switching == "sign" else layer.replace("σ", "s"))
    return "computed torque PD"


def _finite(name: str, value: Any) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be a number, got {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(x):
        raise ValueError(f"{name}: must be a finite number, got {value!r}")
    return x


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ValueError(f"{name}: must be true or false, got {value!r}")
    return value


def _open(name: str, value: Any, lo: float, hi: float) -> float:
    x = _finite(name, value)
    if not lo < x < hi:
        raise ValueError(f"{name}: must be in the open interval ({lo:g}, {hi:g}), got {x!r}")
    return x


def _positive(name: str, value: Any) -> float:
    x = _finite(name, value)
    if not x > 0.0:
        raise ValueError(f"{name}: must be > 0, got {x!r}")
    return x


def _nonneg(name: str, value: Any) -> float:
    x = _finite(name, value)
    if not x >= 0.0:
        raise ValueError(f"{name}: must be >= 0, got {x!r}")
    return x


def _vector(name: str, value: Any, n: int, low: float | None = None, strict: bool = False) -> Vector:
    items = [value] * n if isinstance(value, (int, float)) and not isinstance(value, bool) else value
    try:
        items = list(items)
    except TypeError:
        raise ValueError(f"{name}: must be a number or a sequence of {n} numbers, got {value!r}") from None
    if len(items) != n:
        raise ValueError(f"{name}: must have {n} entries (one per joint), got {len(items)}")
    out = tuple(_finite(f"{name}[{i}]", x) for i, x in enumerate(items))
    if low is not None:
        for i, x in enumerate(out):
            if x < low or (strict and x == low):
                rule = f"> {low:g}" if strict else f">= {low:g}"
                raise ValueError(f"{name}[{i}]: must be {rule}, got {x!r}")
    return out


def _choice(name: str, value: Any, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ValueError(f"{name}: must be one of {', '.join(allowed)}; got {value!r}")


def _control(value: Any, dt: float) -> str | float:
    if value == "continuous":
        return "continuous"
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            raise ValueError(f"control: must be 'continuous' or a sample rate in Hz, got {value!r}") from None
    rate = _positive("control", value)
    steps = 1.0 / (rate * dt)
    if steps < 1.0 - 1e-9 or abs(steps - round(steps)) > 1e-6 * steps:
        raise ValueError(
            f"control: a sample rate must be 1/(m·dt) for a whole m >= 1 (dt = {dt:g} s, so at most {1 / dt:g} Hz), got {rate:g} Hz"
        )
    return rate
