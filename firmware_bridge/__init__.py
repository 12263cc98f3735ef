"""Real e-pucks behind the backend contract, their emulators, and the lab around them.

The e-puck1 advanced-sercom protocol, binary and ASCII (`protocol.py`, `drivers.py`), e-puck2
sercom v2, the serial link with the Bluetooth quirks and reconnection with backoff (`link.py`),
HardwareBackend (`backend.py`) and, for e-puck2 over CAN through Aseba, CanEpuck2Backend
(`aseba.py`, `can_transport.py`), both a RobotBackend (`robot_backend.py`: wheel watchdog, clock,
close, exit stop), firmware emulators on a pty and on python-can's virtual bus (the `emulators`
sub-package), lab and robot configs (`config.py`, `lab.py`), overhead-pose tracking (`tracker.py`, `tracker_node.py`,
`aruco_tracker.py`), and `python -m firmware_bridge probe|calibrate|emulate` (`cli.py`, `calibrate.py`).
docs/firmware-bridge.md, docs/tracking.md, docs/lab.md.
"""
