"""The arm: the robot list and robot.json, Pinocchio models and the plant's uncertainty (eq. 17/19),
the reference (eq. 16/18), the actuators, the noise, the tool's kinematics. Imports no other layer."""
