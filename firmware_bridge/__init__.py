"""Real e-pucks behind the backend contract (issue 6, begun).

Built: the e-puck1 advanced-sercom protocol subset (`protocol.py`), the
serial link with the Bluetooth handshake quirks and HardwareBackend
(`backend.py`, passes the conformance suite), a pty firmware emulator with a
simulated body (`emulator.py`), a wheel watchdog, `hw_configs/` loading
(`config.py`, `lab.py`), the ASCII protocol beside the binary one
(`drivers.py`), reopening a lost port with backoff (`link.py`), and
`python -m firmware_bridge probe|calibrate` (`cli.py`, `calibrate.py`).
See docs/firmware-bridge.md and docs/lab.md for what is built and what is not.
"""
