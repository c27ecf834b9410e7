"""A simulation scenario: robot, controller, gains, uncertainty, noise, actuators and numerics.

:class:`Scenario` is a frozen dataclass; change it with ``dataclasses.replace`` (which
re-validates). Per-joint fields accept a scalar (used for every joint) or a sequence of
length ``dof``; ``None`` takes the robot's default. Every rule below raises ``ValueError``
whose message starts with the field's name and states the allowed range.

Units: β per the surface convention (σ = e + β·sig(ė)^γ for ``printed``, e + β⁻¹·sig(ė)^γ for
``inverse``), k1 in 1/s, k2 in rad^(1−ρ)/s, λ in 1/s, kp in 1/s², kd in 1/s, the super-twisting
gains α (``sta_alpha``) in rad^½/s^(3/2) and β (``sta_beta``) in rad/s³ (the STA of
:class:`~app.core.control.laws.SuperTwisting` reads ``lam``, ``sta_alpha``, ``sta_beta`` and
nothing else of the gains; its sufficient condition is there), boundary Δ in the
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

from dataclasses import asdict, dataclass, fields
from typing import Any

from ..control.laws import CONTROLLERS
from ..model.dynamics import UNCERTAIN
from ..model.robots import ROBOT_NAMES, RobotSpec, check_robot_name, robot_spec
from .rules import Vector, choice, control_rate, flag, nonneg, open_interval, positive, shown, vector

SURFACES = ("printed", "inverse")
# the fields that make a run's *situation* (robot, plant, actuators, noise, horizon, initial
# state): compare mode gives B those of A, a batch needs them common (app.core.studies.compare)
CONDITIONS = ("robot", "uncertainty", "uncertainty_mix", "plant", "friction", "saturate", "noise_power", "noise_sample_time",
              "seed", "duration", "dt", "q_noise", "q0", "v0", "band")
SWITCHINGS = ("sat", "sign")
PLANTS = ("true", "nominal")
VELOCITIES = ("exact", "filtered")
MAX_WORK = 1_000_000  # joint-steps of one run (duration/dt × dof)
MAX_DURATION = 600.0
MAX_SEED = 2**63  # seeds are in [0, MAX_SEED)
# the super-twisting gains unless told otherwise: Levant's practical choice α = 1.5·√L, β = 1.1·L
# for a disturbance rate L = 100 rad/s³ (α = 15, β = 110); they settle the 2-link arm's opening
# case (s in 0.17 s) and meet the sufficient condition (laws.sta_sufficient) for L ≤ 31 rad/s³
STA_ALPHA, STA_BETA = 15.0, 110.0
# the switching function each controller uses unless told otherwise (see :func:`switch_controller`)
DEFAULT_SWITCHING = {"tsm_discontinuous": "sign", "smc": "sat"}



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
    lam: Vector | float | None = 5.0  # the slope λ of the linear surface s = ė + λe (SMC, STA)
    sta_alpha: Vector | float | None = STA_ALPHA  # super-twisting α, rad^½/s^(3/2)
    sta_beta: Vector | float | None = STA_BETA  # super-twisting β, rad/s³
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
        choice("controller", self.controller, tuple(CONTROLLERS))
        choice("surface", self.surface, SURFACES)
        if self.switching is None:
            set_("switching", DEFAULT_SWITCHING.get(self.controller, "sat"))
        choice("switching", self.switching, SWITCHINGS)
        choice("plant", self.plant, PLANTS)
        choice("velocity", self.velocity, VELOCITIES)
        paper = spec.paper
        set_("beta", vector("beta", paper["beta"] if self.beta is None else self.beta, n, low=0.0, strict=True))
        set_("k1", vector("k1", paper["k1"] if self.k1 is None else self.k1, n, low=0.0))
        set_("k2", vector("k2", paper["k2"] if self.k2 is None else self.k2, n, low=0.0))
        set_("lam", vector("lam", 5.0 if self.lam is None else self.lam, n, low=0.0))
        set_("sta_alpha", vector("sta_alpha", STA_ALPHA if self.sta_alpha is None else self.sta_alpha, n, low=0.0))
        set_("sta_beta", vector("sta_beta", STA_BETA if self.sta_beta is None else self.sta_beta, n, low=0.0))
        set_("kp", vector("kp", 100.0 if self.kp is None else self.kp, n, low=0.0))
        set_("kd", vector("kd", 20.0 if self.kd is None else self.kd, n, low=0.0, strict=True))
        set_("gamma", open_interval("gamma", paper["gamma"] if self.gamma is None else self.gamma, 1.0, 2.0))
        set_("rho", open_interval("rho", paper["rho"] if self.rho is None else self.rho, 0.0, 1.0))
        set_("boundary", positive("boundary", self.boundary))
        set_("uncertainty", nonneg("uncertainty", self.uncertainty))
        if self.uncertainty_mix is not None:
            names = UNCERTAIN[spec.uncertainty["kind"]]
            mix = vector("uncertainty_mix", self.uncertainty_mix, len(names), low=0.0)
            if any(x > 1.0 for x in mix):
                raise ValueError(f"uncertainty_mix: every entry must be in [0, 1] ({', '.join(names)}), got {list(mix)}")
            set_("uncertainty_mix", mix)
        set_("friction", flag("friction", self.friction))
        if self.friction and spec.friction is None:
            with_friction = ", ".join(name for name in ROBOT_NAMES if robot_spec(name).friction is not None)
            raise ValueError(f"friction: {self.robot} has no friction model (robots with one: {with_friction})")
        set_("saturate", spec.saturate if self.saturate is None else flag("saturate", self.saturate))
        duration = positive("duration", self.duration)
        if duration > MAX_DURATION:
            raise ValueError(f"duration: must be in (0, {MAX_DURATION:g}] s, got {duration!r}")
        set_("duration", duration)
        dt = positive("dt", self.dt)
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
        set_("noise_power", vector("noise_power", preset_power if self.noise_power is None else self.noise_power, n, low=0.0))
        ts = positive("noise_sample_time", float(paper.get("noise_sample_time", 0.1)) if self.noise_sample_time is None
                       else self.noise_sample_time)
        ratio = ts / dt
        if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * ratio:
            raise ValueError(f"noise_sample_time: must be a whole multiple of dt = {dt:g} s (the noise is held over whole steps), got {ts!r}")
        set_("noise_sample_time", ts)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < MAX_SEED:
            raise ValueError(f"seed: must be an integer in [0, 2**63), got {shown(self.seed)}")
        set_("control", control_rate(self.control, dt))
        set_("q_noise", nonneg("q_noise", self.q_noise))
        set_("velocity_cutoff", positive("velocity_cutoff", self.velocity_cutoff))
        if self.control == "continuous" and (self.q_noise > 0.0 or self.velocity == "filtered"):
            name = "q_noise" if self.q_noise > 0.0 else "velocity"
            raise ValueError(f"{name}: measurement noise and a filtered velocity need a sampled controller (control = a rate in Hz)")
        set_("q0", vector("q0", spec.q0 if self.q0 is None else self.q0, n))
        set_("v0", vector("v0", spec.v0 if self.v0 is None else self.v0, n))
        set_("band", positive("band", self.band))

    @property
    def dof(self) -> int:
        return len(self.beta)  # type: ignore[arg-type]

    @property
    def spec(self) -> RobotSpec:
        """What ``robot.json`` says of the scenario's robot."""
        return robot_spec(self.robot)

    @property
    def uncertain_parameters(self) -> tuple[str, ...]:
        """The names of the uncertain parameters (one entry of ``uncertainty_mix`` each)."""
        return UNCERTAIN[self.spec.uncertainty["kind"]]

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
