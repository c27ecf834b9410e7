"""The fixed list of robots and the data beside their URDFs (``robots/<name>/robot.json``).

A robot is named by one of :data:`ROBOT_NAMES`; nothing here accepts a file path from a user.
Numbers in ``robot.json`` may be written as fractions (``"11/9"``) so that the paper's values
are kept exactly as printed.
"""
from __future__ import annotations

import json
import pathlib
from dataclasses import dataclass
from fractions import Fraction
from functools import lru_cache
from typing import Any

ROBOTS_DIR = pathlib.Path(__file__).resolve().parents[2] / "robots"
ROBOT_NAMES: tuple[str, ...] = ("planar_rr", "puma560")


def number(x: float | int | str) -> float:
    """A JSON number or a fraction string such as ``"11/9"``, as a float."""
    return float(Fraction(x)) if isinstance(x, str) else float(x)


def numbers(xs: list[Any]) -> tuple[float, ...]:
    return tuple(number(x) for x in xs)


@dataclass(frozen=True)
class RobotSpec:
    """What ``robot.json`` says of one robot (see the file for sources and units)."""

    name: str
    title: str
    urdf: pathlib.Path
    joints: tuple[str, ...]
    end_effector: str
    armature: tuple[float, ...]  # kg·m², rotor inertia reflected to each joint
    nominal_mass: dict[str, float]  # link name -> mass the controller believes, kg
    uncertainty: dict[str, Any]
    home: tuple[float, ...]
    q0: tuple[float, ...]
    v0: tuple[float, ...]
    reference: dict[str, tuple[float, ...]]
    paper: dict[str, Any]
    paper_table: dict[str, Any]
    raw: dict[str, Any]

    @property
    def dof(self) -> int:
        return len(self.joints)


def check_robot_name(name: object) -> str:
    """Return ``name`` if it is a known robot, else raise ``ValueError`` naming the choices."""
    if name not in ROBOT_NAMES:
        raise ValueError(f"robot: unknown robot {name!r}; choose one of {', '.join(ROBOT_NAMES)}")
    return str(name)


@lru_cache(maxsize=None)
def robot_spec(name: str) -> RobotSpec:
    """Load ``robots/<name>/robot.json`` for a robot of :data:`ROBOT_NAMES`."""
    name = check_robot_name(name)
    folder = ROBOTS_DIR / name
    raw = json.loads((folder / "robot.json").read_text())
    if "armature" in raw:
        armature = numbers(raw["armature"])
    else:  # motor inertia reflected through the gearbox: Jm·G²
        motor = raw["motor"]
        armature = tuple(number(j) * number(g) ** 2 for j, g in zip(motor["Jm"], motor["G"]))
    ref = raw["reference"]
    paper = dict(raw["paper"])
    for key in ("beta", "k1", "k2"):
        paper[key] = numbers(paper[key])
    for key in ("gamma", "rho"):
        paper[key] = number(paper[key])
    return RobotSpec(
        name=name,
        title=raw["title"],
        urdf=folder / raw["urdf"],
        joints=tuple(raw["joints"]),
        end_effector=raw["end_effector"],
        armature=armature,
        nominal_mass={k: number(v) for k, v in raw["nominal_mass"].items()},
        uncertainty=raw["uncertainty"],
        home=numbers(raw["home"]),
        q0=numbers(raw["q0"]),
        v0=numbers(raw["v0"]),
        reference={k: numbers(ref[k]) for k in ("c0", "c1", "c2", "rates")},
        paper=paper,
        paper_table=raw["paper_table"],
        raw=raw,
    )
