"""Regenerate ``puma560_rtb_reference.json`` (and ``puma560_rtb_friction.json``) from Peter
Corke's Robotics Toolbox for Python.

Source of truth: ``roboticstoolbox-python`` (``roboticstoolbox.models.DH.Puma560``, the same
numbers as the MATLAB toolbox's ``mdl_puma560``), with friction removed (the paper has none).
The wrist (joints 4-6) is locked at q = q̇ = q̈ = 0, so the 3x3 blocks below are exactly the
dynamics of the locked-wrist arm modelled in ``robots/puma560``. Motor inertia Jm·G² is part of
the toolbox's M(q) and of its inverse dynamics. The friction file holds the toolbox's joint-side
friction torque ``Puma560().friction(qd)`` (viscous B·G²·q̇ and Coulomb |G|·Tc±, signs as the
toolbox gives them) at 12 velocities with |q̇| ≥ 0.05 rad/s, and the motor parameters B, Tc, G.

The toolbox is NOT a project dependency; run this in a scratch environment:

    pip install roboticstoolbox-python && python tests/data/make_puma_reference.py
"""
import json
import pathlib

import numpy as np
import roboticstoolbox as rtb

robot = rtb.models.DH.Puma560().nofriction(coulomb=True, viscous=True)
rng = np.random.default_rng(560)
cases = []
for _ in range(12):
    q = np.zeros(6)
    qd = np.zeros(6)
    qdd = np.zeros(6)
    q[:3] = rng.uniform(-np.pi, np.pi, 3)
    qd[:3] = rng.uniform(-2.0, 2.0, 3)
    qdd[:3] = rng.uniform(-5.0, 5.0, 3)
    cases.append(
        {
            "q": q[:3].tolist(),
            "qd": qd[:3].tolist(),
            "qdd": qdd[:3].tolist(),
            "M": robot.inertia(q)[:3, :3].tolist(),
            "C": robot.coriolis(q, qd)[:3, :3].tolist(),
            "G": robot.gravload(q)[:3].tolist(),
            "tau": robot.rne(q, qd, qdd)[:3].tolist(),
        }
    )
out = {
    "source": "roboticstoolbox-python %s, models.DH.Puma560().nofriction(); wrist q4..6 = 0"
    % rtb.__version__,
    "gravity": 9.81,
    "cases": cases,
}
path = pathlib.Path(__file__).with_name("puma560_rtb_reference.json")
path.write_text(json.dumps(out, indent=1))
print("wrote", path, len(cases), "cases")

# friction (the optional plant term of robots/puma560/robot.json "friction")
full = rtb.models.DH.Puma560()
rng = np.random.default_rng(561)
fcases = []
for _ in range(12):
    qd = np.zeros(6)
    qd[:3] = rng.uniform(0.05, 2.0, 3) * rng.choice([-1, 1], 3)
    fcases.append({"qd": qd[:3].tolist(), "tau_friction": full.friction(qd)[:3].tolist()})
links = [{"B": float(link.B), "Tc": [float(x) for x in link.Tc], "G": float(link.G)} for link in full.links[:3]]
fout = {
    "source": "roboticstoolbox-python %s, models.DH.Puma560().friction(qd), wrist q̇4..6 = 0; joint-side torque"
    % rtb.__version__,
    "links": links,
    "cases": fcases,
}
fpath = pathlib.Path(__file__).with_name("puma560_rtb_friction.json")
fpath.write_text(json.dumps(fout, indent=1))
print("wrote", fpath, len(fcases), "cases")
