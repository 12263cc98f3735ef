"""Real e-pucks over Bluetooth serial and CAN (issue 6: not built yet).

This package will implement the backend contract for physical e-puck1 and
e-puck2 robots, with firmware emulators for CI. Nothing here is usable yet.
"""
