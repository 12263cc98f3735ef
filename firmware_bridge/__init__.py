"""Real e-pucks behind the backend contract (issue 6, begun).

Built: the e-puck1 advanced-sercom protocol subset (`protocol.py`), the
serial link with the Bluetooth handshake quirks and HardwareBackend
(`backend.py`, passes the conformance suite), a pty firmware emulator with a
simulated body (`emulator.py`), a wheel watchdog, `hw_configs/` loading
(`config.py`, `lab.py`) and `python -m firmware_bridge probe`.
Not yet: e-puck2 sercom v2 and CAN, reconnect with backoff, signal handling,
tracking and homing (see docs/firmware-bridge.md).
"""
