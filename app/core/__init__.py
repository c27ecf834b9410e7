"""tsmc-lab simulation core: arm models, controllers, paper scenarios, simulation, metrics.

Public API (the UI and notebooks use only this)::

    from app.core import load_arm, paper_scenario, simulate
    arm = load_arm("planar_rr")                  # or "puma560"
    arm.nominal.mass_matrix(q); arm.plant(uncertainty=1.0).gravity(q)
    sc = paper_scenario("puma560")               # frozen; dataclasses.replace(sc, beta=...)
    res = simulate(sc)                           # arrays + res.metrics (one dict per joint)

This package never imports the UI.
"""
from .controllers import CONTROLLERS
from .dynamics import Arm, ArmDynamics, load_arm
from .metrics import METRIC_KEYS
from .robots import ROBOT_NAMES, robot_spec
from .scenario import SURFACES, SWITCHINGS, Scenario, paper_scenario
from .simulate import Result, simulate
from .trajectory import ExpTrajectory

__all__ = [
    "CONTROLLERS",
    "METRIC_KEYS",
    "ROBOT_NAMES",
    "SURFACES",
    "SWITCHINGS",
    "Arm",
    "ArmDynamics",
    "ExpTrajectory",
    "Result",
    "Scenario",
    "load_arm",
    "paper_scenario",
    "robot_spec",
    "simulate",
]
