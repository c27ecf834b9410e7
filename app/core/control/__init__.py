"""The control laws: continuous TSM (eq. 8, 12-13 corrected), discontinuous TSM (10-11), conventional
SMC, computed torque, each written once. Imports no other layer."""
