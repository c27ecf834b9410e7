"""tsmc-lab's science: arm models, control laws, scenarios, simulation, studies. Never imports the UI.

Every public name is importable from here (the UI and notebooks use only this)::

    from app.core import load_arm, paper_scenario, simulate, simulate_accurate, predict
    arm = load_arm("planar_rr")                  # or "puma560", "ur5", …
    sc = paper_scenario("puma560")               # frozen; dataclasses.replace(sc, beta=...)
    res = simulate(sc)                           # arrays + res.metrics (one dict per joint)

The sub-packages are the layers, each importing only those before it:

    model/     the arm: robots, Pinocchio models and the plant's uncertainty, reference, actuators, noise, kinematics
    control/   the control laws (eqs. 8-13 corrected, SMC, computed torque, super-twisting), written once
    scenario/  what a run is: Scenario and its rules, named cases, preset files and codes
    sim/       running one: setup (the arm resolved once), kernels (C++ and Python), simulate, batch, accurate, live, metrics
    run/       where runs happen: child processes, executors (embedded or dask)
    studies/   questions over many runs: predictions, compare, gain maps, Monte Carlo, lessons, notes

Names are resolved on first use (PEP 562), so ``import app.core`` stays light: a child process
or ``python -m app --help`` loads only what it uses.
"""
from __future__ import annotations

import importlib
from typing import Any

# public name -> the module (under app.core) that defines it
_EXPORTS: dict[str, str] = {}
for _module, _names in {
    "model.robots": "ROBOT_NAMES RobotSpec robot_spec",
    "model.dynamics": "Arm ArmDynamics Limits joint_limits load_arm",
    "model.trajectory": "ExpTrajectory",
    "model.kinematics": "ToolKinematics",
    "control.laws": "CONTROLLERS",
    "scenario.definition": "CONDITIONS MAX_WORK SURFACES SWITCHINGS Scenario",
    "scenario.cases": "CONTROLLER_FIELDS beta_reading controller_label describe noise_level opening_scenario paper_scenario preset_noise switch_controller "
                      "with_noise_level",
    "scenario.presets": "MAX_JSON decode encode from_preset_json to_notebook to_preset_json to_script",
    "sim.kernel": "build_kernel_in_background kernel_info",
    "sim.metrics": "EFFORT_KEYS METRIC_KEYS TIME_KEYS TRANSIENT_FALL comparable manifold_for over_joints transient_start",
    "sim.result": "Result thin",
    "sim.setup": "prepare",
    "sim.simulate": "simulate",
    "sim.accurate": "simulate_accurate",
    "sim.accuracy": "agreement",
    "sim.batch": "simulate_batch",
    "sim.export": "to_csv to_json",
    "sim.live": "DRAG_STIFFNESS FIXED KICK_TIME WINDOW Event LiveRun Pacer default_kick",
    "run.isolated": "ChildStartError IsolatedSimulator SimulationProcessDied",
    "run.executors": "DaskExecutor EmbeddedExecutor Executor InThread Runner make_executor parse_workers",
    "run.cluster": "local_client",
    "studies.theory": "predict",
    "studies.compare": "EFFORTS EffortMatch better effort match_effort matched same_conditions search_factor",
    "studies.sweep": "GAINS MAP_SUMMARY MAX_CELLS GainMap axis check_axes check_map gain_map map_in_slices pareto_front",
    "studies.montecarlo": "Study check_study equal_effort study",
    "studies.lessons": "Lesson Runs lessons true_metrics",
    "studies.notes": "notes",
    "studies.challenge": "GOALS Challenge Score display_name entry_case score",
    "studies.tune": "OBJECTIVES PEAK_OF Constraints Objective TuneResult check_tune evaluate_with free_gains robust_cases tune",
}.items():
    _EXPORTS.update(dict.fromkeys(_names.split(), _module))

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'app.core' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value  # the next lookup is a plain attribute
    return value


def __dir__() -> list[str]:
    return __all__
