"""The action module and the agents, in the simulator, judged by the pose-only observer."""

import numpy as np
import pytest

from chains.pair import PairConfig, run_pairs
from controller.behaviours import ActionModule, ActionParams, object_bearing
from controller.kernels import BEHAVIOUR_L, BEHAVIOUR_NONE, BEHAVIOUR_R
from controller.proximity import ProximityFilter

FLOOR = np.full(8, 67.0)


def test_object_bearing_points_at_the_sensor_that_sees_it():
    raw = np.tile(FLOOR, (3, 1))
    raw[0, 2] = 500      # ps2: right side
    raw[1, 5] = 500      # ps5: left side
    raw[2, [0, 7]] = 500  # both front sensors
    bearing, strongest = object_bearing(raw, 67.0)
    assert np.degrees(bearing) == pytest.approx([-90, 90, 0], abs=1)
    assert np.all(strongest == 500)


def test_dance_turns_towards_its_side_and_random_walk_goes_forward():
    module = ActionModule(3, seeds=[1, 2, 3])
    raw = np.tile(FLOOR, (3, 1))
    raw[:, [0, 7]] = 300                               # an object ahead
    speeds = module.command(raw, np.array([BEHAVIOUR_L, BEHAVIOUR_R, BEHAVIOUR_NONE], dtype=np.int8))
    left, right = speeds[:, 0], speeds[:, 1]
    # object ahead: "dance L" must turn right to put it on its left, "dance R" the other way
    assert right[0] < left[0] and right[1] > left[1]
    assert left[2] > 0 and right[2] > 0                # random walk: forward


def test_crash_recovery_backs_off_and_overrides_behaviour():
    p = ActionParams()
    module = ActionModule(1, seeds=[0], params=p)
    raw = np.tile(FLOOR, (1, 1))
    raw[0, 0] = p.recovery_raw + 100
    for behaviour in (BEHAVIOUR_L, BEHAVIOUR_NONE):
        speeds = module.command(raw, np.array([behaviour], dtype=np.int8))
        assert np.all(speeds < 0)
    ticks = 0
    clear = np.tile(FLOOR, (1, 1))
    while np.all(module.command(clear, np.array([BEHAVIOUR_NONE], dtype=np.int8)) < 0):
        ticks += 1
    assert ticks == round(p.recovery_s / p.tick_s) - 2   # two ticks used above, then the rest of the back-off


def test_proximity_filter_uses_the_mean_of_the_last_ten_readings():
    f = ProximityFilter(1, threshold=100.0)
    near = np.full((1, 8), 67.0)
    near[0, 3] = 400.0
    far = np.full((1, 8), 67.0)
    assert not f.update(far)[0]
    assert f.update(near)[0]                          # mean of (67, 400) = 233.5
    for _ in range(3):
        f.update(far)
    assert f.update(far)[0]                           # (400 + 5*67)/6 = 122.5: still detected
    for _ in range(10):
        detected = f.update(far)[0]
    assert not detected                               # the near reading has left the window
    f.reset()
    assert f.count[0] == 0


@pytest.fixture(scope="module")
def expert_pairs():
    combos = {("R", "R"): "dance", ("L", "L"): "dance", ("R", "L"): "crash", ("L", "R"): "crash"}
    out = {}
    n = 40
    config = PairConfig(t_learn_s=60.0)         # 4 episodes a run: 160 per combination
    for (a, b), expected in combos.items():
        runs, _ = run_pairs(range(500, 500 + n), [a] * n, config, partners=[b] * n)
        verdicts = []                            # each episode's verdicts, in order ([] without a meeting)
        for r in runs:
            by_episode = [[] for _ in range(round(config.t_learn_s / config.t_reset_s))]
            for _, episode, kind, _ in r.outcomes:
                by_episode[episode].append(kind)
            verdicts += by_episode
        out[(a, b)] = (expected, verdicts)
    return out


@pytest.mark.parametrize("combo", [("R", "R"), ("L", "L"), ("R", "L"), ("L", "R")])
def test_expert_pairs_dance_when_alike_and_crash_when_opposite(expert_pairs, combo):
    expected, verdicts = expert_pairs[combo]
    # the robots start 0.345 m apart: some 15 s episodes end before they meet (§4.2.1: a reset "usually"
    # leads to an episode); every pair that meets must end judged by the directions alone. (Met at an
    # angle, opposite experts can look like a dance for the 0.8 s window before they crash: the episode's
    # last verdict is the crash, and about 1 % of opposite meetings end judged a dance only: 8 of 751 episodes
    # in docs/task.md, "Oblique meetings".)
    last = [v[-1] for v in verdicts if v]
    assert len(last) >= 0.6 * len(verdicts), (combo, verdicts)
    rate = sum(x == expected for x in last) / len(last)
    assert rate >= 0.95, (combo, last)
    if expected == "dance":
        assert all(v == ["dance"] for v in verdicts if v)           # alike experts are never judged to crash


def test_crash_stall_probe_halts_a_crashed_pair_and_keeps_punishing(tmp_path):
    """PairConfig.crash_stall_s (a probe, off by default): after a judged crash the pair stands still
    until the reset and is punished again every tick for crash_stall_s."""
    from dataclasses import replace

    config = replace(PairConfig(t_learn_s=15.0), crash_stall_s=0.5)
    runs, finals = run_pairs(range(500, 504), ["R"] * 4, config, partners=["L"] * 4, record=[(0, 0)])
    kinds = [k for _, _, k, _ in runs[0].outcomes]
    assert kinds[0] == "crash" and kinds[1:] == ["stall"] * 5          # 0.5 s = 5 ticks, then nothing more
    assert all(da == config.task.da_punish for _, _, k, da in runs[0].outcomes)
    rec = finals.recordings[0]
    crash_tick = rec.t.index(runs[0].outcomes[0][0])
    poses = np.array(rec.poses[crash_tick + 2:])          # one tick for the stall to reach the wheels
    assert np.allclose(poses, poses[0], atol=1e-6)         # nobody moves until the reset
    off, _ = run_pairs(range(500, 504), ["R"] * 4, PairConfig(t_learn_s=15.0), partners=["L"] * 4)
    assert all("stall" not in [k for _, _, k, _ in r.outcomes] for r in off)
