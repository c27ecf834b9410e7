"""Running a scenario: the arm resolved once (setup), the kernels that step the closed loop, one run
(simulate), many at once (batch), the continuous-time solution (accurate) and its verdict (accuracy),
live mode, metrics and exports."""
