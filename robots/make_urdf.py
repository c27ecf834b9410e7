"""Write the URDF models kept in ``robots/`` (run from anywhere: ``python robots/make_urdf.py``).

The URDFs are committed; this script is how they were made, and ``tests/test_robots.py``
checks that the committed files equal its output. Numbers a URDF cannot hold (armature,
nominal parameters, uncertainty, reference trajectory, paper gains) live in each robot's
``robot.json``; so do the joint limits written here (its ``limits``: the numbers and their source).

planar_rr
    The paper's 2-link arm (Appendix A, Table III): point masses m1 = 0.5 kg, m2 = 1.5 kg (the
    *true* values) at the tips of links of length l1 = 1 m, l2 = 0.85 m. It moves in the
    vertical x-z plane; both joint axes are -y, so q1 is measured up from the horizontal +x
    axis and gravity (-z) gives G(q) of eq. (21).

puma560
    Joints 1-3 of the PUMA 560 in Peter Corke's Robotics Toolbox (``models.DH.Puma560``,
    standard DH, same numbers as MATLAB ``mdl_puma560``). Each revolute joint i rotates link
    frame L_i = F_{i-1}·Rz(q_i); the DH frame is F_i = L_i·Tz(d_i)·Tx(a_i)·Rx(α_i). Corke gives
    each link's centre of mass r_i and inertia I_i in F_i; they are written into L_i here. The
    wrist joints 4-6 are *fixed* joints at q = 0, so Pinocchio lumps their masses onto link 3
    (the paper's "q4 = q5 = q6 = 0"). Visuals are primitives only.
"""
from __future__ import annotations

import json
import math
import pathlib

HERE = pathlib.Path(__file__).resolve().parent

CREAM = "0.86 0.83 0.74 1"
DARK = "0.22 0.23 0.26 1"
ACCENT = "0.85 0.33 0.10 1"
STEEL = "0.55 0.58 0.62 1"


def _f(x: float) -> str:
    """Format a float so that it round-trips exactly (repr); -0.0 is written as 0.0."""
    return "0.0" if x == 0 else repr(float(x))


def _vec(v) -> str:
    return " ".join(_f(x) for x in v)


COLOR_NAMES = {CREAM: "cream", DARK: "dark", ACCENT: "accent", STEEL: "steel"}


def _material(color: str) -> str:
    return f'<material name="{COLOR_NAMES[color]}"><color rgba="{color}"/></material>'


def _visual(geom: str, xyz=(0, 0, 0), rpy=(0, 0, 0), color: str = CREAM) -> str:
    return (
        f'    <visual><origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>'
        f"<geometry>{geom}</geometry>{_material(color)}</visual>\n"
    )


def _cyl(r: float, length: float) -> str:
    return f'<cylinder radius="{_f(r)}" length="{_f(length)}"/>'


def _box(x: float, y: float, z: float) -> str:
    return f'<box size="{_f(x)} {_f(y)} {_f(z)}"/>'


def _sphere(r: float) -> str:
    return f'<sphere radius="{_f(r)}"/>'


def _inertial(mass: float, xyz, rpy=(0, 0, 0), diag=(0, 0, 0)) -> str:
    ixx, iyy, izz = diag
    return (
        f'    <inertial><origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/><mass value="{_f(mass)}"/>'
        f'<inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(izz)}"/>'
        "</inertial>\n"
    )


def _link(name: str, body: str = "") -> str:
    return f'  <link name="{name}">\n{body}  </link>\n'


def limits(robot: str) -> tuple[list, list]:
    """(effort N·m, velocity rad/s) per revolute joint, from ``robots/<robot>/robot.json`` "limits"."""
    lim = json.loads((HERE / robot / "robot.json").read_text())["limits"]
    return lim["effort"], lim["velocity"]


def _joint(name: str, kind: str, parent: str, child: str, xyz, rpy=(0, 0, 0), axis=(0, 0, 1),
           effort: float = 0.0, velocity: float = 0.0) -> str:
    out = (
        f'  <joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>'
    )
    if kind == "revolute":
        out += f'<axis xyz="{_vec(axis)}"/><limit lower="-12.566" upper="12.566" effort="{effort:g}" velocity="{velocity:g}"/>'
    return out + "</joint>\n"


def planar_rr() -> str:
    l1, l2, m1, m2 = 1.0, 0.85, 0.5, 1.5  # Table III (true masses)
    effort, velocity = limits("planar_rr")
    down = (0.0, math.pi / 2, 0.0)  # Ry(90°): a cylinder's z axis along +x
    s = '<?xml version="1.0"?>\n<robot name="planar_rr">\n'
    s += _link(
        "base_link",
        _visual(_box(0.3, 0.3, 0.06), xyz=(0, 0, -1.17), color=DARK)
        + _visual(_cyl(0.05, 1.1), xyz=(0, 0.12, -0.6), color=STEEL)
        + _visual(_cyl(0.09, 0.08), xyz=(0, 0.06, 0), rpy=(math.pi / 2, 0, 0), color=DARK),
    )
    s += _joint("joint1", "revolute", "base_link", "link1", (0, 0, 0), axis=(0, -1, 0), effort=effort[0], velocity=velocity[0])
    s += _link(
        "link1",
        _inertial(m1, (l1, 0, 0))
        + _visual(_cyl(0.035, l1), xyz=(l1 / 2, 0, 0), rpy=down, color=CREAM)
        + _visual(_sphere(0.08), xyz=(l1, 0, 0), color=ACCENT),
    )
    s += _joint("joint2", "revolute", "link1", "link2", (l1, 0, 0), axis=(0, -1, 0), effort=effort[1], velocity=velocity[1])
    s += _link(
        "link2",
        _inertial(m2, (l2, 0, 0))
        + _visual(_cyl(0.03, l2), xyz=(l2 / 2, 0, 0), rpy=down, color=CREAM)
        + _visual(_sphere(0.1), xyz=(l2, 0, 0), color=ACCENT),
    )
    s += _joint("tool_joint", "fixed", "link2", "tool", (l2, 0, 0))
    s += _link("tool")
    return s + "</robot>\n"


# Corke, Robotics Toolbox for Python, models/DH/Puma560.py (standard DH, SI units).
PUMA_DH = [  # d, a, alpha
    (0.6718299999999999, 0.0, math.pi / 2),
    (0.0, 0.4318, 0.0),
    (0.15005, 0.0203, -math.pi / 2),
    (0.4318, 0.0, math.pi / 2),
    (0.0, 0.0, -math.pi / 2),
    (0.0, 0.0, 0.0),
]
PUMA_MASS = [0.0, 17.4, 4.8, 0.82, 0.34, 0.09]
PUMA_COM = [
    (0.0, 0.0, 0.0),
    (-0.3638, 0.006, 0.2275),
    (-0.0203, -0.0141, 0.07),
    (0.0, 0.019, 0.0),
    (0.0, 0.0, 0.0),
    (0.0, 0.0, 0.032),
]
PUMA_I = [  # principal (diagonal) inertia about the centre of mass, in F_i
    (0.0, 0.35, 0.0),
    (0.13, 0.524, 0.539),
    (0.066, 0.086, 0.0125),
    (0.0018, 0.0013, 0.0018),
    (0.0003, 0.0004, 0.0003),
    (0.00015, 0.00015, 0.00004),
]


def _dh_point(d: float, a: float, alpha: float, r) -> tuple[float, float, float]:
    """Point r given in F_i, expressed in L_i: p = (a, 0, d) + Rx(alpha)·r."""
    c, s = math.cos(alpha), math.sin(alpha)
    x, y, z = r
    return (a + x, c * y - s * z, d + s * y + c * z)


def puma560() -> str:
    s = '<?xml version="1.0"?>\n<robot name="puma560">\n'
    s += _link(
        "base_link",
        _visual(_cyl(0.2, 0.04), xyz=(0, 0, 0.02), color=DARK)
        + _visual(_cyl(0.11, 0.5), xyz=(0, 0, 0.29), color=CREAM),
    )
    visuals = {
        1: _visual(_cyl(0.12, 0.14), xyz=(0, 0, 0.6), color=DARK)
        + _visual(_cyl(0.1, 0.22), xyz=(0, -0.02, 0.6718), rpy=(math.pi / 2, 0, 0), color=CREAM),
        # L2: x along the upper arm, z along the shoulder axis (world -y at q1 = 0).
        2: _visual(_cyl(0.11, 0.12), xyz=(0, 0, 0.08), color=DARK)
        + _visual(_box(0.56, 0.16, 0.11), xyz=(0.16, 0, 0.11), color=CREAM)
        + _visual(_cyl(0.085, 0.13), xyz=(0.4318, 0, 0.13), color=DARK),
        # L3: the forearm runs along +y from the elbow offset (a3, 0, d3).
        3: _visual(_box(0.13, 0.2, 0.12), xyz=(0.0203, 0.02, 0.15), color=CREAM)
        + _visual(_cyl(0.055, 0.3), xyz=(0.0203, 0.25, 0.15), rpy=(-math.pi / 2, 0, 0), color=CREAM)
        + _visual(_sphere(0.06), xyz=(0.0203, 0.4318, 0.15005), color=DARK),
        6: _visual(_cyl(0.035, 0.06), xyz=(0, 0, 0.03), color=ACCENT),
    }
    parent = "base_link"
    origin = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    effort, velocity = limits("puma560")
    for i in range(6):
        d, a, alpha = PUMA_DH[i]
        name = f"link{i + 1}"
        kind = "revolute" if i < 3 else "fixed"  # wrist locked at q4 = q5 = q6 = 0
        lim = dict(effort=effort[i], velocity=velocity[i]) if i < 3 else {}
        s += _joint(f"joint{i + 1}", kind, parent, name, origin[0], origin[1], **lim)
        com = _dh_point(d, a, alpha, PUMA_COM[i])
        body = _inertial(PUMA_MASS[i], com, rpy=(alpha, 0, 0), diag=PUMA_I[i]) + visuals.get(i + 1, "")
        s += _link(name, body)
        parent = name
        origin = (a, 0.0, d), (alpha, 0.0, 0.0)  # D_i = Tz(d)·Tx(a)·Rx(alpha), as xyz + rpy
    s += _joint("tool_joint", "fixed", parent, "tool", origin[0], origin[1])
    s += _link("tool")
    return s + "</robot>\n"


BUILDERS = {"planar_rr": planar_rr, "puma560": puma560}


def main() -> None:
    for name, build in BUILDERS.items():
        path = HERE / name / f"{name}.urdf"
        path.write_text(build())
        print("wrote", path)


if __name__ == "__main__":
    main()
