"""Simulated e-pucks in a pymunk world, behind the backend contract (controller/backend.py).

`world.py` (physics, tank-pattern drive, arenas tiled so each is bit-identical alone or in a
batch), `ir.py` (IR ray casting with the Webots response table and noise), `backend.py`
(SimBackend), `overhead_camera.py` (a simulated overhead camera for the tracker). docs/simulator.md.
"""
