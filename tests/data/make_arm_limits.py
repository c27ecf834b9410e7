"""Regenerate ``arm_limits.json``: each arm's joint effort (N·m) and velocity (rad/s) limits as
their sources give them, the test data of ``tests/test_robots.py``.

* PUMA 560 (joints 1-3): Peter Corke's Robotics Toolbox for Python gives no torque limits in
  its model (``models.DH.Puma560`` sets ``qlim`` only, no ``tlim`` nor ``qdlim``); its own
  example of ``payload_capacity`` (``roboticstoolbox/robot/Dynamics.py``) uses the joint torque
  limits [56, 97, 52, 10, 10, 10] N·m, "the motor fuse limits from Table 2.17 of *Visual Control
  of Robots*, Corke (1996)". Those are read here from the toolbox's source. No velocity limit
  has a source there (``velocity``: null).
* The example-robot-data arms: the ``<limit>`` of each of the arm's joints in the package's URDF
  (each robot folder's README names the vendor description it comes from).
* The 2-link arm: the paper names no actuator, so no source exists (``source``: null).

Neither package is a project dependency of this script's kind: run it in a scratch environment
(``pip download --no-deps roboticstoolbox-python==1.5.0`` and unzip the wheel, or install it)::

    python tests/data/make_arm_limits.py [PATH/TO/roboticstoolbox]
"""
import importlib.util
import json
import pathlib
import re
import sys
import xml.etree.ElementTree as ET

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(ROOT))

from app.core.model.robots import ROBOT_NAMES, robot_spec  # noqa: E402


def toolbox_folder() -> pathlib.Path:
    if len(sys.argv) > 1:
        return pathlib.Path(sys.argv[1])
    spec = importlib.util.find_spec("roboticstoolbox")
    if spec is None or spec.origin is None:
        raise SystemExit("roboticstoolbox not found: give the path of its package folder")
    return pathlib.Path(spec.origin).parent


def puma() -> dict:
    rtb = toolbox_folder()
    dist = [m.group(1) for p in rtb.parent.glob("roboticstoolbox_python-*.dist-info")
            if (m := re.fullmatch(r"roboticstoolbox_python-(.+)\.dist-info", p.name))]
    version = dist[0] if dist else "unknown"
    dynamics = (rtb / "robot" / "Dynamics.py").read_text()
    assert "motor fuse limits from" in dynamics and "Table 2.17" in dynamics
    (values,) = set(re.findall(r"payload_capacity\(sol\.q, \[([^\]]*)\]", dynamics))
    effort = [float(x) for x in values.split(",")]
    model = (rtb / "models" / "DH" / "Puma560.py").read_text()
    assert "tlim=" not in model and "qdlim=" not in model  # the model itself has neither
    return {
        "source": f"roboticstoolbox-python {version}, roboticstoolbox/robot/Dynamics.py, the example of "
                  "DynamicsMixin.payload_capacity: 'the motor fuse limits from Table 2.17 of \"Visual Control of "
                  "Robots\", Corke (1996)', joint torques [56, 97, 52, 10, 10, 10] N·m for joints 1-6; "
                  "models.DH.Puma560 sets no torque (tlim) or velocity (qdlim) limits",
        "effort": effort[:3],
        "velocity": None,
    }


def urdf_limits(name: str) -> dict:
    spec = robot_spec(name)
    root = ET.parse(spec.urdf).getroot()
    joints = {j.get("name"): j.find("limit") for j in root.findall("joint")}  # not a transmission's <joint>
    folder = spec.urdf.parents[1]
    readme = (folder / "README.md").read_text() if (folder / "README.md").exists() else ""
    upstream = next((line.split(":", 1)[1].strip() for line in readme.splitlines() if line.startswith("upstream:")), "")
    upstream = re.sub(r"^https?://[^/]+/", "", upstream)  # the repository's path, without its host
    return {
        "source": f"example-robot-data 6.0.0, {spec.urdf.relative_to(spec.mesh_root)} (upstream, as its README says: {upstream})",
        "effort": [float(joints[j].get("effort")) for j in spec.joints],
        "velocity": [float(joints[j].get("velocity")) for j in spec.joints],
    }


out = {"note": "joint effort limits in N·m, velocity limits in rad/s, per joint of the model (robot.json 'joints')",
       "planar_rr": {"source": None, "effort": None, "velocity": None,
                     "why": "the paper's 2-link arm (Appendix A) names no actuator: no limit has a source"},
       "puma560": puma()}
for robot in ROBOT_NAMES:
    if robot_spec(robot).mesh_root is not None:
        out[robot] = urdf_limits(robot)
path = HERE / "arm_limits.json"
path.write_text(json.dumps(out, indent=1, ensure_ascii=False) + "\n")
print("wrote", path)
