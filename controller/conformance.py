"""The conformance suite every backend must pass (the pattern of Nengo's and
PettingZoo's in-package test suites), shipped so a third-party backend runs it too.

Each check takes ``make``, a zero-argument callable returning a fresh backend
with at least one robot, and raises AssertionError on a violation. Checks of
optional features run when the backend declares the feature in
``capabilities``; otherwise they assert that using it raises NotSupported
with the declared reason.

This module is also a pytest plugin (``pytest_plugins = ["controller.conformance"]``):
a test that asks for ``conformance_check`` runs once per check, and calls it with
its own ``backend_factory`` fixture (docs/backends.md has the five-line example).
``tests/test_backend_conformance.py`` runs it on every one of our backends by name.
The plugin needs no pytest import, so controller stays free of test dependencies.
"""
from __future__ import annotations

import math

import numpy as np

from .backend import (DETERMINISTIC, IR_MAX_RAW, MAX_WHEEL_SPEED, N_IR, OPTIONAL_FEATURES, PLACE, TRUE_POSES,
                      Backend, NotSupported)


def check_declarations(make) -> None:
    b = make()
    with b:
        assert isinstance(b, Backend)
        assert isinstance(b.name, str) and b.name
        caps, unsup = set(b.capabilities), set(b.unsupported)
        assert caps <= set(OPTIONAL_FEATURES), f"unknown capabilities {caps - set(OPTIONAL_FEATURES)}"
        assert not caps & unsup, f"declared both supported and unsupported: {caps & unsup}"
        assert caps | unsup == set(OPTIONAL_FEATURES), \
            f"undeclared optional features: {set(OPTIONAL_FEATURES) - caps - unsup}"
        for feature, reason in b.unsupported.items():
            assert isinstance(reason, str) and len(reason) > 10, f"{feature}: give a reason"


def check_robot_ids(make) -> None:
    with make() as b:
        ids = b.robot_ids
        assert len(ids) >= 1 and len(set(ids)) == len(ids) and all(isinstance(i, str) for i in ids)
        assert b.n_robots == len(ids) and b.robot_ids == ids


def check_proximity(make) -> None:
    with make() as b:
        for _ in range(3):
            raw = b.read_proximity()
            assert raw.shape == (b.n_robots, N_IR), raw.shape
            assert raw.dtype == np.int32, raw.dtype
            assert raw.min() >= 0 and raw.max() <= IR_MAX_RAW


def check_wheel_speed_validation(make) -> None:
    with make() as b:
        n = b.n_robots
        for bad in (np.zeros((n, 3)), np.zeros(n), np.full((n, 2), np.nan), np.full((n, 2), np.inf)):
            try:
                b.set_wheel_speeds(bad)
            except ValueError:
                pass
            else:
                raise AssertionError(f"accepted malformed wheel speeds {bad!r}")
        b.set_wheel_speeds(np.full((n, 2), 5 * MAX_WHEEL_SPEED))   # clipped, not rejected
        b.stop()


def check_clock(make) -> None:
    with make() as b:
        t0 = b.time()
        assert math.isfinite(t0)
        b.advance(0.1)
        t1 = b.time()
        assert t1 > t0 and abs((t1 - t0) - 0.1) < 0.05, (t0, t1)
        b.advance(0.0)
        assert b.time() >= t1


def check_stop_and_close(make) -> None:
    b = make()
    b.set_wheel_speeds(np.full((b.n_robots, 2), 300.0))
    b.stop()
    b.close()
    b.close()   # idempotent


def check_place_and_poses(make) -> None:
    with make() as b:
        if not b.supports(TRUE_POSES):
            _assert_not_supported(b, TRUE_POSES, b.poses)
            return
        poses = b.poses()
        assert poses.shape == (b.n_robots, 3) and np.all(np.isfinite(poses))
        if not b.supports(PLACE):
            _assert_not_supported(b, PLACE, lambda: b.place(0, poses[0]))
            return
        target = poses[0].copy()
        target[2] = 1.0
        b.place(0, target)
        assert np.allclose(b.poses()[0], target, atol=1e-9)
        b.stop()
        b.advance(0.5)
        assert np.allclose(b.poses()[0], target, atol=1e-6), "a stopped robot moved"
        b.set_wheel_speeds(np.tile([400.0, 400.0], (b.n_robots, 1)))
        b.advance(0.5)
        moved = b.poses()[0, :2] - target[:2]
        forward = np.array([math.cos(target[2]), math.sin(target[2])])
        assert moved @ forward > 0.01, "forward wheel speeds did not move the robot forward"


def check_determinism(make) -> None:
    def run():
        with make() as b:
            out = []
            speeds = np.tile([300.0, 500.0], (b.n_robots, 1))
            for _ in range(20):
                b.set_wheel_speeds(speeds)
                b.advance(0.1)
                out.append(b.read_proximity())
            return np.array(out), (b.poses() if b.supports(TRUE_POSES) else None)
    b = make()
    deterministic = b.supports(DETERMINISTIC)
    b.close()
    if not deterministic:
        return
    (ra, pa), (rb, pb) = run(), run()
    assert np.array_equal(ra, rb), "same construction and calls gave different readings"
    assert (pa is None and pb is None) or np.array_equal(pa, pb)


def _assert_not_supported(b, feature, call) -> None:
    try:
        call()
    except NotSupported as exc:
        assert feature in str(exc)
    else:
        raise AssertionError(f"{feature} is not declared but did not raise NotSupported")


CHECKS = [check_declarations, check_robot_ids, check_proximity, check_wheel_speed_validation, check_clock,
          check_stop_and_close, check_place_and_poses, check_determinism]


def pytest_generate_tests(metafunc) -> None:
    """The plugin: every test asking for ``conformance_check`` runs once per check, named after it."""
    if "conformance_check" in metafunc.fixturenames:
        metafunc.parametrize("conformance_check", CHECKS, ids=[check.__name__ for check in CHECKS])
