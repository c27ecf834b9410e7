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

ROBOTS_DIR = pathlib.Path(__file__).resolve().parents[3] / "robots"
PAPER_ROBOTS: tuple[str, ...] = ("planar_rr", "puma560")
ROBOT_NAMES: tuple[str, ...] = PAPER_ROBOTS + ("ur5", "panda", "z1", "xarm7", "so100")


@lru_cache(maxsize=None)
def package_root(package: str) -> pathlib.Path:
    """The ``robots/`` folder of an installed URDF package (only example-robot-data)."""
    if package != "example-robot-data":
        raise ValueError(f"urdf_package: only example-robot-data is known, got {package!r}")
    import importlib.metadata

    for f in importlib.metadata.files("example-robot-data") or ():
        if str(f).endswith("share/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"):
            return pathlib.Path(str(f.locate())).parents[2]
    raise RuntimeError("example-robot-data is installed without its robots/ folder")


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
    short: str  # the name in a menu: fits a dropdown on a projector (the title says the rest)
    urdf: pathlib.Path
    joints: tuple[str, ...]  # the model's joints, in order (locked joints excluded)
    locked_joints: dict[str, float]  # joint name -> its fixed position (always 0: made a fixed joint)
    mesh_root: pathlib.Path | None  # where package:// mesh paths resolve (None: primitives only)
    end_effector: str
    armature: tuple[float, ...]  # kg·m², rotor inertia reflected to each joint
    nominal_mass: dict[str, float]  # link name -> mass the controller believes, kg
    uncertainty: dict[str, Any]
    home: tuple[float, ...]
    q0: tuple[float, ...]
    v0: tuple[float, ...]
    reference: dict[str, tuple[float, ...]]
    paper: dict[str, Any]  # the preset's gains (the paper's for the paper robots)
    paper_table: dict[str, Any] | None  # the paper's printed table, where there is one
    camera: dict[str, tuple[float, ...]]
    floor_z: float
    saturate: bool  # default of Scenario.saturate: clip τ at the URDF effort limits
    friction: dict[str, Any] | None  # the joint friction model (motor side, see robot.json), or None
    limits: dict[str, Any]  # where the URDF's effort and velocity limits come from ("source"; None: no source)
    raw: dict[str, Any]

    @property
    def from_paper(self) -> bool:
        return self.paper_table is not None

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
    package = raw.get("urdf_package")
    mesh_root = package_root(package) if package else None
    urdf = (mesh_root if mesh_root else folder) / raw["urdf"]
    if "armature" in raw:
        armature = numbers(raw["armature"])
    else:  # motor inertia reflected through the gearbox: Jm·G²
        motor = raw["motor"]
        armature = tuple(number(j) * number(g) ** 2 for j, g in zip(motor["Jm"], motor["G"]))
    ref = raw["reference"]
    paper = dict(raw.get("paper") or raw["preset"])
    for key in ("beta", "k1", "k2"):
        paper[key] = numbers(paper[key])
    for key in ("gamma", "rho"):
        paper[key] = number(paper[key])
    return RobotSpec(
        name=name,
        title=raw["title"],
        short=raw.get("short", raw["title"]),
        urdf=urdf,
        joints=tuple(raw["joints"]),
        locked_joints={k: float(v) for k, v in raw.get("locked_joints", {}).items()},
        mesh_root=mesh_root,
        end_effector=raw["end_effector"],
        armature=armature,
        nominal_mass={k: number(v) for k, v in raw["nominal_mass"].items()},
        uncertainty=raw["uncertainty"],
        home=numbers(raw["home"]),
        q0=numbers(raw["q0"]),
        v0=numbers(raw["v0"]),
        reference={k: numbers(ref[k]) for k in ("c0", "c1", "c2", "rates")},
        paper=paper,
        paper_table=raw.get("paper_table"),
        camera={k: numbers(v) for k, v in raw["camera"].items()},
        floor_z=float(raw.get("floor_z", 0.0)),
        saturate=bool(raw.get("saturate", False)),
        friction=raw.get("friction"),
        limits=raw["limits"],
        raw=raw,
    )
