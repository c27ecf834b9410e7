"""Regenerate ``puma560_rtb_reference.json`` from Peter Corke's Robotics Toolbox for Python.

Source of truth: ``roboticstoolbox-python`` (``roboticstoolbox.models.DH.Puma560``, the same
numbers as the MATLAB toolbox's ``mdl_puma560``), with friction removed (the paper has none).
The wrist (joints 4-6) is locked at q = q̇ = q̈ = 0, so the 3x3 blocks below are exactly the
dynamics of the locked-wrist arm modelled in ``robots/puma560``. Motor inertia Jm·G² is part of
the toolbox's M(q) and of its inverse dynamics.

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
