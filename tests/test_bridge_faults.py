"""Link faults against the emulator: garbled and lost bytes, a stuck controller, a pause, a disconnect
mid-episode and the reconnection after it. Times are measured and printed (pytest -s shows them)."""
import time

import numpy as np
import pytest

from firmware_bridge.backend import Backoff, HardwareBackend, LinkError
from firmware_bridge.emulators.emulator import Epuck1Emulator

FAST = Backoff(attempts=3, base_s=0.1, max_s=0.4)


def wait_for(condition, limit_s: float, step_s: float = 0.005) -> float:
    """Seconds until condition() holds; fails after limit_s."""
    start = time.monotonic()
    while not condition():
        if time.monotonic() - start > limit_s:
            raise AssertionError(f"not within {limit_s} s")
        time.sleep(step_s)
    return time.monotonic() - start


@pytest.mark.parametrize("protocol", ["binary", "ascii"])
def test_garbled_bytes_never_give_impossible_readings(protocol):
    emu = Epuck1Emulator(seed=21, garble=0.3)
    try:
        with HardwareBackend([emu.port], timeout=0.6, protocol=protocol, watchdog_s=None) as b:
            readings = np.concatenate([b.read_proximity() for _ in range(25)])
            b.set_wheel_speeds([[100, -100]])
        assert readings.shape == (25, 8) and readings.min() >= 0 and readings.max() <= 4095
        if protocol == "ascii":                   # a flipped byte is not ASCII: detected and asked again
            assert emu.received["ascii", "N"] > 25
    finally:
        emu.stop()


@pytest.mark.parametrize("protocol", ["binary", "ascii"])
def test_lost_replies_are_asked_again(protocol):
    # exact losses (a random loss rate fails now and then by chance: four losses in a row are a link error)
    emu = Epuck1Emulator(seed=22)
    emu.world.proximity(0)    # compiled here, not in the emulator's thread behind the first timed-out read
    try:
        with HardwareBackend([emu.port], timeout=0.3, protocol=protocol, watchdog_s=None) as b:
            for lost in (1, 2, 3):                          # up to the 3 retries: the read succeeds
                asked = emu.received[(protocol, "N")]
                emu.lose_next(lost)
                assert b.read_proximity().shape == (1, 8)
                assert emu.received[(protocol, "N")] == asked + lost + 1
            emu.lose_next(4)                                # one more than the retries: a clear error
            with pytest.raises(LinkError, match="after 4 attempts"):
                b.read_proximity()
            assert b.read_proximity().shape == (1, 8)      # and the link works on
    finally:
        emu.stop()


@pytest.mark.realtime
def test_a_stuck_controller_is_stopped_by_the_watchdog_in_time():
    emu = Epuck1Emulator(seed=23)
    watchdog_s = 0.4
    try:
        with HardwareBackend([emu.port], watchdog_s=watchdog_s) as b:
            b.set_wheel_speeds([[300, 300]])
            commanded = time.monotonic()
            while time.monotonic() - commanded < 0.2:        # still reading sensors, no wheel command
                b.read_proximity()
            assert emu.speeds.tolist() == [300.0, 300.0]
            stopped = wait_for(lambda: emu.speeds[0] == 0, 2.0) + 0.2
            print(f"watchdog stop {stopped:.3f} s after the last wheel command (watchdog_s {watchdog_s})")
            assert watchdog_s <= stopped < watchdog_s + 0.25
            assert b.watchdog_stops == 1
    finally:
        emu.stop()


def test_a_pause_longer_than_the_retries_is_a_link_error_then_the_link_works_again():
    emu = Epuck1Emulator(seed=24)
    emu.world.proximity(0)    # compiled here: in a fresh clone the first read after the pause waited for numba
    try:
        with HardwareBackend([emu.port], timeout=0.15, watchdog_s=None, quiet_s=0.1) as b:
            emu.pause(1.5)
            start = time.monotonic()
            with pytest.raises(LinkError, match="no complete reply"):
                b.read_proximity()
            assert time.monotonic() - start < 1.5               # 4 timed-out attempts and drains, no hang
            time.sleep(max(0.0, start + 1.6 - time.monotonic()))
            assert b.read_proximity().shape == (1, 8)
            assert b.links[0].reconnections == 0                # a silence is not a lost port
    finally:
        emu.stop()


@pytest.mark.parametrize("model, protocol", [("e-puck1", "binary"), ("e-puck2", "ascii")])
def test_disconnect_mid_episode_then_reconnection(model, protocol):
    """Driving; the link drops; the controller gets LinkError (no crash, no hang); the link comes back;
    the watchdog stops the robot that kept driving meanwhile; commands work again."""
    emu = Epuck1Emulator(seed=25, model=model, reconnectable=True)
    watchdog_s = 0.3
    b = HardwareBackend([emu.port], model=model, protocol=protocol, timeout=0.3, watchdog_s=watchdog_s,
                        reconnect=FAST, on_close=emu.stop)
    try:
        for _ in range(5):                                        # an episode under way
            b.set_wheel_speeds([[300, 300]])
            b.read_proximity()
            b.advance(0.02)
        emu.drop()
        start = time.monotonic()
        errors = 0
        for call in (b.stop, b.read_proximity):                   # the controller carries on, and fails cleanly
            with pytest.raises(LinkError, match="not back after 3 reconnection attempts"):
                call()                                            # (a failed stop leaves the watchdog armed)
            errors += 1
        down_s = time.monotonic() - start
        bound = 2 * 2 * sum(FAST.delays()) + 2.0                 # two calls, each may wait for the watchdog's round
        print(f"{errors} LinkErrors in {down_s:.2f} s while the link was down")
        assert down_s < bound
        assert emu.speeds.tolist() == [300.0, 300.0]             # nothing can stop it while the link is down
        emu.reconnect()
        back = time.monotonic()
        stopped = wait_for(lambda: emu.speeds[0] == 0, 3.0)      # the watchdog, retrying, gets through
        print(f"robot stopped {stopped:.2f} s after the link came back")
        assert stopped < FAST.max_s + 1.0
        assert b.read_proximity().shape == (1, 8)
        reconnection_s = time.monotonic() - back
        print(f"reconnected and read {reconnection_s:.2f} s after the link came back")
        b.set_wheel_speeds([[200, 200]])
        assert b.read_proximity().shape == (1, 8)
        assert emu.speeds.tolist() == [200.0, 200.0]              # commands work again
        assert b.links[0].reconnections == 1 and "Version" in b.firmware[0]
    finally:
        b.close()
    assert emu.speeds.tolist() == [0.0, 0.0]


def test_a_robot_that_never_comes_back_fails_in_bounded_time_and_close_does_not_hang():
    emu = Epuck1Emulator(seed=26, reconnectable=True)
    b = HardwareBackend([emu.port], timeout=0.2, watchdog_s=None, reconnect=FAST)
    emu.drop()
    start = time.monotonic()
    with pytest.raises(LinkError) as err:
        b.set_wheel_speeds([[100, 100]])
    assert time.monotonic() - start < sum(FAST.delays()) + 1.0
    assert emu.port in str(err.value) and "in range" in str(err.value)
    start = time.monotonic()
    b.close()
    assert time.monotonic() - start < sum(FAST.delays()) + 1.5
    emu.stop()


def test_one_dead_robot_does_not_keep_the_others_driving():
    alive, dead = Epuck1Emulator(seed=27), Epuck1Emulator(seed=28, reconnectable=True)
    b = HardwareBackend([dead.port, alive.port], timeout=0.2, watchdog_s=None, reconnect=Backoff(1, 0.05, 0.05))
    try:
        b.set_wheel_speeds([[300, 300], [300, 300]])
        dead.drop()
        with pytest.raises(LinkError, match=dead.port):
            b.stop()
        wait_for(lambda: alive.speeds[0] == 0, 1.0)      # a speed command has no reply: let it arrive
    finally:
        b.close()
        alive.stop()
        dead.stop()


def test_reconnect_needs_a_stable_port():
    emu = Epuck1Emulator(seed=29)
    try:
        with pytest.raises(RuntimeError, match="reconnectable"):
            emu.reconnect()
    finally:
        emu.stop()
