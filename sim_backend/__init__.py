"""Simulated e-pucks in a pymunk world (issue 3: not built yet).

This package will implement the backend contract (IR proximity in, wheel
speeds out, a clock) for simulated e-pucks. Nothing here is usable yet.
"""
