"""Emulated e-pucks for tests, dry runs and `python -m firmware_bridge emulate`: the real bytes, a simulated body.

``emulator.py``: e-puck1/e-puck2 serial firmware on a pseudo-terminal; ``can_emulator.py``: an e-puck2
Aseba node on a python-can bus; ``emulated_world.py``: the simulated world several emulated robots share.
Nothing outside tests, dry runs and the ``emulate`` command needs them (firmware_bridge.lab imports them
only for ports named "emulated").
"""
