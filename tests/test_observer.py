"""Reward observer of the L/R dancing task (chains/observer.py, docs/task.md).

Every scenario is a scripted pose sequence (T, 2, 3) at 0.1 s ticks: closed
forms for the dances, a small unicycle simulation (bodies stop at contact,
like stalled Stage robots) for approaches and crashes.
"""
import math

import numpy as np
import pytest

from chains.observer import (LEFT, OUTCOME_CRASH, OUTCOME_DANCE, OUTCOME_NONE, RIGHT, RewardObserver,
                             TaskParams, centre_distance, fitted_change, partner_bearing, relative_bearing)

TICK = 0.1
RADIUS = 0.0355
WINDOW = TaskParams().dance_window_s


# --- scenarios ------------------------------------------------------------------------------

def dance(sense=LEFT, v=0.1, radius=0.05, approach_s=2.0, circle_s=10.0, leave_s=3.0, tick=TICK):
    """Both robots drive in on parallel lines 2*radius apart, circle their midpoint (sense: LEFT = CCW)
    at speed v with tangent headings, then leave along their tangents. radius may be a function of t."""
    r_of = radius if callable(radius) else (lambda t: radius)
    n = round((approach_s + circle_s + leave_s) / tick) + 1
    out = np.zeros((n, 2, 3))
    phi = -sense * math.pi / 2          # robot 0's angle around the midpoint when circling starts
    for k in range(n):
        t = k * tick
        if t < approach_s:              # robot 0 at y = -sense*r heading +x; robot 1 mirrored
            r = r_of(approach_s)
            a = np.array([-v * (approach_s - t), -sense * r, 0.0])
        elif t <= approach_s + circle_s:
            r = r_of(t)
            if k and (k - 1) * tick >= approach_s:
                phi += sense * v * tick / r
            a = np.array([r * math.cos(phi), r * math.sin(phi), phi + sense * math.pi / 2])
        else:                           # straight on along the last tangent
            a = a_end.copy()
            a[:2] += v * (t - t_end) * np.array([math.cos(a[2]), math.sin(a[2])])
        if t <= approach_s + circle_s:
            a_end, t_end = a.copy(), t
        out[k, 0] = a
        out[k, 1] = [-a[0], -a[1], a[2] + math.pi]
    return out


def _move(poses, v, w, dt):
    h = poses[:, 2] + w * dt / 2
    return np.stack([poses[:, 0] + v * dt * np.cos(h), poses[:, 1] + v * dt * np.sin(h),
                     poses[:, 2] + w * dt], axis=1)


def simulate(start, control, seconds, tick=TICK, substeps=10):
    """Unicycle robots; control(t, poses) -> (v (2,), w (2,)). A substep that would push the bodies
    into each other is not taken: they stay in contact, as stalled robots do."""
    poses = np.array(start, dtype=float)
    out = [poses.copy()]
    for k in range(round(seconds / tick)):
        v, w = (np.asarray(x, dtype=float) for x in control(k * tick, poses))
        for _ in range(substeps):
            new = _move(poses, v, w, tick / substeps)
            if centre_distance(new) < 2 * RADIUS and centre_distance(new) < centre_distance(poses):
                break
            poses = new
        out.append(poses.copy())
    return np.array(out)


def head_on(v=0.1, seconds=8.0, back_at=4.5):
    """Straight at each other until touching, stalled, then backing off."""
    return simulate([[-0.25, 0, 0], [0.25, 0, math.pi]],
                    lambda t, p: ((v, v) if t < back_at else (-v, -v), (0, 0)), seconds)


def oblique_crash(first=LEFT, v=0.08, w=0.8, seconds=6.0):
    """Robot 0 dances `first`, robot 1 the opposite: they veer to the same side and collide obliquely."""
    def control(t, p):
        near = centre_distance(p) < 0.14          # the partner is in IR range
        return (v, v), (first * w * near, -first * w * near)
    return simulate([[-0.3, 0, 0], [0.3, 0, math.pi]], control, seconds)


def pass_by(v=0.1, gap=0.12, seconds=8.0, tick=TICK):
    """Parallel lines `gap` apart, passing each other."""
    x0 = v * seconds / 2
    return simulate([[-x0, 0, 0], [x0, gap, math.pi]], lambda t, p: ((v, v), (0, 0)), seconds, tick)


def circle_still_partner(spin=0.0, seconds=10.0):
    """Robot 0 circles robot 1 counter-clockwise at 0.1 m; robot 1 stands still (or spins on the spot)."""
    t = np.arange(round(seconds / TICK) + 1) * TICK
    phi = -math.pi / 2 + 1.0 * t                   # 0.1 m/s around a 0.1 m radius
    out = np.zeros((len(t), 2, 3))
    out[:, 0] = np.stack([0.1 * np.cos(phi), 0.1 * np.sin(phi), phi + math.pi / 2], axis=1)
    out[:, 1, 2] = 0.3 + spin * t
    return out


def far_apart(seconds=10.0):
    """Both robots circling counter-clockwise on their own, 1 m apart."""
    t = np.arange(round(seconds / TICK) + 1) * TICK
    phi = 2.0 * t
    out = np.zeros((len(t), 2, 3))
    for i, cx in enumerate((0.0, 1.0)):
        out[:, i] = np.stack([cx + 0.05 * np.cos(phi), 0.05 * np.sin(phi), phi + math.pi / 2], axis=1)
    return out


def jitter(poses, seed, mm=2.0, deg=2.0):
    """Tracking noise: uniform +-mm on x, y and +-deg on the heading, headings reported in [0, 2 pi)."""
    rng = np.random.default_rng(seed)
    noisy = poses.copy()
    noisy[..., :2] += rng.uniform(-mm, mm, poses[..., :2].shape) / 1000
    noisy[..., 2] = np.mod(noisy[..., 2] + np.radians(rng.uniform(-deg, deg, poses[..., 2].shape)), 2 * math.pi)
    return noisy


def fit(seq, n):
    """Truncate or pad (robots standing still) to n ticks."""
    return seq[:n] if len(seq) >= n else np.concatenate([seq, np.repeat(seq[-1:], n - len(seq), axis=0)])


def run(*scenarios, params=TaskParams(), tick=TICK, observer=None, t0=0.0):
    """Feed equal-length scenarios as pairs of one observer; returns (times, outcome, direction, da)."""
    obs = observer or RewardObserver(len(scenarios), params, tick)
    poses = np.stack(scenarios, axis=1)               # (T, n_pairs, 2, 3)
    times = t0 + np.arange(len(poses)) * tick
    res = [obs.update(t, p) for t, p in zip(times, poses)]
    return (times, np.array([r.outcome for r in res]), np.array([r.direction for r in res]),
            np.array([r.da for r in res]))


def events(times, outcome, direction, da, pair=0):
    """The ticks with a decision for one pair: [(t, outcome, direction, da)]."""
    hit = np.flatnonzero(outcome[:, pair])
    return [(round(times[k], 6), int(outcome[k, pair]), int(direction[k, pair]), float(da[k, pair])) for k in hit]


def meet_time(seq, tick=TICK):
    return np.flatnonzero(centre_distance(seq) < TaskParams().meet_distance)[0] * tick


# --- (1), (2) dances ---------------------------------------------------------------------------

@pytest.mark.parametrize("sense", [LEFT, RIGHT])
def test_circling_each_other_is_one_dance(sense):
    seq = dance(sense)
    ev = events(*run(seq))
    assert [e[1:] for e in ev] == [(OUTCOME_DANCE, sense, 1.0)]
    t_meet = meet_time(seq)
    assert t_meet < ev[0][0] <= t_meet + WINDOW + 0.25


def test_dance_repeats_every_repeat_dance_s():
    seq = dance(LEFT, circle_s=10.0)
    ev = events(*run(seq, params=TaskParams(repeat_dance_s=3.0)))
    times = [e[0] for e in ev]
    assert len(ev) >= 3 and all(e[1:] == (OUTCOME_DANCE, LEFT, 1.0) for e in ev)
    assert np.allclose(np.diff(times), 3.0, atol=1e-6)
    assert times[-1] <= 2.0 + 10.0 + WINDOW          # nothing once the circling is a window old


def test_graze_while_dancing_is_not_a_crash():
    # circling at 0.1 m, then (still circling) closing in to touching bodies
    seq = dance(LEFT, radius=lambda t: 0.05 if t < 5.0 else 0.036, circle_s=8.0, leave_s=0.0)
    assert centre_distance(seq).min() < TaskParams().crash_distance
    assert [e[1] for e in events(*run(seq))] == [OUTCOME_DANCE]


def test_contact_after_the_dance_stopped_is_a_crash():
    danced = dance(LEFT, circle_s=3.0, leave_s=0.0)
    still = np.repeat(danced[-1:], round(3.0 / TICK), axis=0)
    facing = still[-1].copy()
    facing[0, 2] = relative_bearing(facing)
    facing[1, 2] = facing[0, 2] + math.pi
    bump = simulate(facing, lambda t, p: ((0.05, 0.05), (0, 0)), 3.0)
    seq = np.concatenate([danced, still, bump])
    ev = events(*run(seq))
    assert [e[1] for e in ev] == [OUTCOME_DANCE, OUTCOME_CRASH]
    assert ev[1][3] == -0.5 and ev[1][0] > len(danced) * TICK + WINDOW


# --- (3), (4) crashes --------------------------------------------------------------------------

def test_head_on_contact_is_one_crash():
    seq = head_on()
    ev = events(*run(seq))
    assert [e[1:] for e in ev] == [(OUTCOME_CRASH, 0, -0.5)]
    t_touch = np.flatnonzero(centre_distance(seq) < TaskParams().crash_distance)[0] * TICK
    assert t_touch <= ev[0][0] <= t_touch + 0.15


def test_repeat_crash_punishes_every_tick_of_contact_and_only_contact():
    seq = head_on()                                   # stalled in contact, then backing off at 4.5 s
    contact = centre_distance(seq) < TaskParams().crash_distance
    ev = events(*run(seq, params=TaskParams(repeat_crash_s=0.1)))
    assert all(e[1:] == (OUTCOME_CRASH, 0, -0.5) for e in ev)
    punished = np.round(np.array([e[0] for e in ev]) / TICK).astype(int)
    hold = round(TaskParams().crash_hold_s / TICK) + 1
    held = [k for k in range(hold - 1, len(seq)) if contact[k - hold + 1:k + 1].all()]
    assert punished.tolist() == held and len(held) > 10          # each tick the contact has been held
    assert len(events(*run(seq))) == 1                           # the default: once


def test_under_the_latch_the_crash_readings_deliver_the_same_da():
    """With DA latched a judged crash's -0.5 is delivered every tick until the robots part, so punishing it again
    while they touch, or until they part, delivers the same DA: the three crash readings of the one-model
    search are one model under the latch (docs/reproduction.md, "Study v5"); only the outcome log differs."""
    seq = head_on()                                   # stalled in contact, then backing off at 4.5 s
    delivered, logged = [], []
    for repeat, until_apart in ((None, False), (0.1, False), (0.1, True)):
        params = TaskParams(da_latch=True, repeat_crash_s=repeat, repeat_crash_until_apart=until_apart)
        obs = RewardObserver(1, params, TICK)
        res = [obs.update(t, p[None]) for t, p in zip(np.arange(len(seq)) * TICK, seq)]
        delivered.append(np.array([r.robot_da[0] for r in res]))
        logged.append(sum(int(r.outcome[0] == OUTCOME_CRASH) for r in res))
    assert (delivered[0] < 0).sum() > 10                           # the held punishment, tick after tick
    assert np.array_equal(delivered[0], delivered[1]) and np.array_equal(delivered[0], delivered[2])
    assert logged[0] == 1 and logged[1] > 10 and logged[2] >= logged[1]


def crash_then_dance():
    """A head-on crash, a short back-off (the robots stay in one interaction), then circling each other (LEFT)."""
    crash = head_on(seconds=3.0, back_at=2.8)
    circle = dance(LEFT, approach_s=0.0, circle_s=6.0, leave_s=0.0)
    turn = -math.pi / 2                               # rotate the circling so robot 0 starts where it backed off to
    c, s = math.cos(turn), math.sin(turn)
    rotated = circle.copy()
    rotated[..., 0], rotated[..., 1] = c * circle[..., 0] - s * circle[..., 1], s * circle[..., 0] + c * circle[..., 1]
    rotated[..., 2] += turn
    seq = np.concatenate([crash, rotated])
    met = round(meet_time(seq) / TICK)
    assert centre_distance(seq)[met:].max() < TaskParams().leave_distance     # one interaction from the meeting on
    return seq


def test_after_a_crash_only_contact_is_judged_unless_dance_after_crash():
    seq = crash_then_dance()
    assert [e[1] for e in events(*run(seq))] == [OUTCOME_CRASH]
    latched = TaskParams(da_latch=True, dance_after_crash=True)
    times, outcome, direction, da = run(seq, params=latched)
    assert [e[1:] for e in events(times, outcome, direction, da)] == [(OUTCOME_CRASH, 0, -0.5),
                                                                       (OUTCOME_DANCE, LEFT, 1.0)]
    t_dance = times[np.flatnonzero(outcome[:, 0] == OUTCOME_DANCE)[0]]
    assert 3.0 < t_dance <= 3.0 + WINDOW                            # judged on the circling, within a window of it
    t_crash = times[np.flatnonzero(outcome[:, 0] == OUTCOME_CRASH)[0]]
    obs = RewardObserver(1, latched, TICK)
    delivered = np.array([obs.update(t, p[None]).robot_da[0] for t, p in zip(times, seq)])
    assert set(delivered[(times >= t_crash) & (times < t_dance)].ravel()) == {-0.5}   # the crash's DA held ...
    assert set(delivered[times >= t_dance].ravel()) == {1.0}                         # ... until the dance's


@pytest.mark.parametrize("first", [LEFT, RIGHT])       # L-R and R-L (Fig. 3.1 c, d)
def test_opposite_dances_collide_obliquely_and_crash(first):
    seq = oblique_crash(first)
    line = relative_bearing(seq[-1])
    assert abs(wrap_deg(seq[-1, 0, 2] - line)) > 10      # oblique, not head-on
    assert [e[1:] for e in events(*run(seq))] == [(OUTCOME_CRASH, 0, -0.5)]


def wrap_deg(a):
    return math.degrees(math.atan2(math.sin(a), math.cos(a)))


def test_a_new_meeting_after_leaving_is_judged_afresh():
    seq = simulate([[-0.25, 0, 0], [0.25, 0, math.pi]],
                   lambda t, p: ((0.1, 0.1) if t < 4 or t >= 7 else (-0.1, -0.1), (0, 0)), 12.0)
    assert centre_distance(seq).max() > TaskParams().leave_distance
    assert [e[1] for e in events(*run(seq))] == [OUTCOME_CRASH, OUTCOME_CRASH]


# --- (5), (6), (7) nothing -----------------------------------------------------------------

@pytest.mark.parametrize("v", [0.1, 0.03])            # fast: too brief to fill a window; slow: no turning
def test_pass_by_is_nothing(v):
    seq = pass_by(v, seconds=0.6 / v)
    assert centre_distance(seq).min() < TaskParams().meet_distance
    _, outcome, _, da = run(seq)
    assert (outcome == OUTCOME_NONE).all() and (da == 0).all()


@pytest.mark.parametrize("spin", [0.0, 2.0])          # standing still; spinning on the spot
def test_circling_a_still_partner_is_nothing(spin):
    _, outcome, _, _ = run(circle_still_partner(spin))
    assert (outcome == OUTCOME_NONE).all()


def test_far_apart_is_nothing():
    obs = RewardObserver(1)
    _, outcome, _, _ = run(far_apart(), observer=obs)
    assert (outcome == OUTCOME_NONE).all() and not obs.pair_interacting.any()


# --- (8) reset -----------------------------------------------------------------------------

def test_reset_starts_a_new_interaction():
    seq = dance(LEFT, circle_s=12.0)
    obs = RewardObserver(2)
    first, second = seq[:60], seq[60:]               # reset at t = 6 s, in the middle of the circling
    ev0 = events(*run(first, first, observer=obs))
    obs.reset(arenas=[0])
    ev1 = run(second, second, observer=obs, t0=len(first) * TICK)
    assert [e[1] for e in ev0] == [OUTCOME_DANCE]
    again = events(*ev1, pair=0)
    assert [e[1:] for e in again] == [(OUTCOME_DANCE, LEFT, 1.0)]
    assert again[0][0] == pytest.approx(6.0 + WINDOW, abs=0.15)
    assert events(*ev1, pair=1) == []                # untouched pair: still the same interaction


def test_reset_after_teleport_judges_the_replayed_crash():
    seq = head_on(back_at=99)
    obs = RewardObserver(1)
    ev = events(*run(seq, observer=obs))
    obs.reset(np.array([True]))
    ev += events(*run(seq, observer=obs, t0=len(seq) * TICK))
    assert [e[1] for e in ev] == [OUTCOME_CRASH, OUTCOME_CRASH]
    with pytest.raises(ValueError, match="t must increase"):
        obs.update(0.0, seq[0][None])


# --- (9) batches ---------------------------------------------------------------------------

def transformed(seq, angle, shift, mirror=False):
    """The same scene rotated, shifted and optionally mirrored (y -> -y)."""
    s = seq.copy()
    if mirror:
        s[..., 1], s[..., 2] = -s[..., 1], -s[..., 2]
    c, si = math.cos(angle), math.sin(angle)
    x, y = s[..., 0].copy(), s[..., 1].copy()
    s[..., 0], s[..., 1] = c * x - si * y + shift[0], si * x + c * y + shift[1]
    s[..., 2] += angle
    return s


def test_batch_gives_the_same_outcomes_as_single_runs():
    n = 150
    scenes = [dance(LEFT), dance(RIGHT), head_on(), oblique_crash(LEFT), pass_by(0.03, seconds=20),
              circle_still_partner(), far_apart(), dance(LEFT, circle_s=4.0)]
    scenes = [fit(s, n) for s in scenes]
    batch = run(*scenes)
    for i, s in enumerate(scenes):
        alone = run(s)
        for b, a in zip(batch[1:], alone[1:]):
            np.testing.assert_array_equal(b[:, i], a[:, 0])
    kinds = [sorted({e[1:] for e in events(*batch, pair=i)}) for i in range(len(scenes))]
    assert kinds == [[(1, 1, 1.0)], [(1, -1, 1.0)], [(2, 0, -0.5)], [(2, 0, -0.5)], [], [], [], [(1, 1, 1.0)]]


def test_outcomes_do_not_depend_on_where_the_scene_is():
    rng = np.random.default_rng(3)
    base = [dance(LEFT), head_on(), pass_by(0.03, seconds=20)]
    n = min(len(s) for s in base)
    ref = run(*[fit(s, n) for s in base])
    for mirror in (False, True):
        moved = [transformed(fit(s, n), rng.uniform(-math.pi, math.pi), rng.uniform(-5, 5, 2), mirror)
                 for s in base]
        out = run(*moved)
        np.testing.assert_array_equal(out[1], ref[1])
        np.testing.assert_array_equal(out[2], -ref[2] if mirror else ref[2])


# --- (10) tracking noise -------------------------------------------------------------------

@pytest.mark.parametrize("seed", range(5))
def test_jittered_poses_classify_the_same(seed):
    scenes = [dance(LEFT), dance(RIGHT), pass_by(0.1, seconds=6), pass_by(0.03, seconds=20), head_on(),
              circle_still_partner()]
    n = min(len(s) for s in scenes)
    res = run(*[jitter(fit(s, n), seed * 10 + i) for i, s in enumerate(scenes)])
    got = [[e[1:] for e in events(*res, pair=i)] for i in range(len(scenes))]
    assert got == [[(1, 1, 1.0)], [(1, -1, 1.0)], [], [], [(2, 0, -0.5)], []]


@pytest.mark.parametrize("seed", range(3))
def test_camera_rate_tracks_classify_the_same(seed):
    tick = 1 / 30
    scenes = [dance(LEFT, tick=tick), pass_by(0.03, seconds=20, tick=tick)]
    n = min(len(s) for s in scenes)
    res = run(*[jitter(fit(s, n), seed * 10 + i) for i, s in enumerate(scenes)], tick=tick)
    assert [e[1:] for e in events(*res, pair=0)] == [(1, 1, 1.0)]
    assert events(*res, pair=1) == []


# --- helpers -------------------------------------------------------------------------------

def test_geometry_helpers():
    poses = np.array([[0.0, 0.0, 0.0], [0.0, 0.1, math.pi]])   # partner straight up
    assert centre_distance(poses) == pytest.approx(0.1)
    assert relative_bearing(poses) == pytest.approx(math.pi / 2)
    # robot 0 faces +x: partner on its left; robot 1 faces -x: partner (below) on its left too
    np.testing.assert_allclose(partner_bearing(poses), [math.pi / 2, math.pi / 2])
    t = np.arange(21) * 0.1
    wrapped = np.mod(3.0 * t, 2 * math.pi) - math.pi               # 6 rad in 2 s, wrapped
    assert fitted_change(t, wrapped) == pytest.approx(6.0)


# --- (11) invalid input ----------------------------------------------------------------------

@pytest.mark.parametrize("change, message", [
    (dict(meet_distance=0.3), "meet_distance < leave_distance"),
    (dict(crash_distance=0.06), "2 \\* robot_radius"),
    (dict(crash_distance=0.2), "crash_distance < meet_distance"),
    (dict(dance_window_s=0), "dance_window_s must be > 0"),
    (dict(dance_bearing_deg=-5), "dance_bearing_deg must be > 0"),
    (dict(min_speed=-0.01), "min_speed must be >= 0"),
    (dict(repeat_dance_s=0), "repeat_dance_s must be None or > 0"),
    (dict(da_reward=float("nan")), "da_reward must be a finite number"),
    (dict(robot_radius="big"), "robot_radius must be a finite number"),
])
def test_invalid_params_raise(change, message):
    with pytest.raises(ValueError, match=message):
        TaskParams(**change)


def test_invalid_observer_and_poses_raise():
    with pytest.raises(ValueError, match="n_arenas must be an integer >= 1"):
        RewardObserver(0)
    with pytest.raises(ValueError, match="tick_s must be a positive"):
        RewardObserver(1, tick_s=0)
    with pytest.raises(ValueError, match="must span at least 2 ticks"):
        RewardObserver(1, TaskParams(dance_window_s=0.1), tick_s=0.1)
    with pytest.raises(ValueError, match="task must be a TaskParams"):
        RewardObserver(1, task={"meet_distance": 0.1})
    obs = RewardObserver(2)
    with pytest.raises(ValueError, match=r"shape \(n_arenas, robots_per_arena, 3\) = \(2, 2, 3\).*got \(2, 3\)"):
        obs.update(0.0, np.zeros((2, 3)))
    with pytest.raises(ValueError, match="got \\(3, 2, 3\\)"):
        obs.update(0.0, np.zeros((3, 2, 3)))
    bad = np.zeros((2, 2, 3))
    bad[1, 0, 2] = np.nan
    with pytest.raises(ValueError, match=r"NaN or infinity \(arenas \[1\]\)"):
        obs.update(0.0, bad)
    obs.update(0.0, np.zeros((2, 2, 3)) + [[[0, 0, 0], [1, 0, 0]]])
    with pytest.raises(ValueError, match="t must increase"):
        obs.update(0.0, np.zeros((2, 2, 3)))


# --- (12) several robots per arena ---------------------------------------------------------

FAR = 3.0      # m between scenes put in one arena: farther than leave_distance plus any scene's extent


def arena(n_robots, placed, n=None):
    """One arena's poses (T, n_robots, 3): each (scene, (i, j)) in ``placed`` puts the scene's two robots
    at indices i, j, every scene FAR from the others; robots in no scene stand still, FAR apart."""
    n = n or min(len(s) for s, _ in placed)
    out = np.zeros((n, n_robots, 3))
    for r in range(n_robots):
        out[:, r, :2] = (FAR * r, -FAR)
    for s, (scene, (i, j)) in enumerate(placed):
        seq = fit(scene, n).copy()
        seq[..., 0] += FAR * s
        out[:, i], out[:, j] = seq[:, 0], seq[:, 1]
    return out


def run_arenas(*arenas, params=TaskParams(), tick=TICK):
    """Feed equal-length arenas (T, R, 3) to one observer; returns (times, judgements)."""
    obs = RewardObserver(len(arenas), params, tick, robots_per_arena=arenas[0].shape[1])
    poses = np.stack(arenas, axis=1)                  # (T, n_arenas, R, 3)
    times = np.arange(len(poses)) * tick
    return times, [obs.update(t, p) for t, p in zip(times, poses)]


def pair_events(times, judged, arena_k, pair):
    """[(t, outcome, direction, da)] of one pair of one arena."""
    q = judged[0].pairs.index(pair)
    return [(round(t, 6), int(j.pair_outcome[arena_k, q]), int(j.pair_direction[arena_k, q]),
             float(j.pair_da[arena_k, q])) for t, j in zip(times, judged) if j.pair_outcome[arena_k, q]]


def test_pairs_are_every_pair_of_an_arena_in_a_fixed_order():
    assert RewardObserver(1).pairs == ((0, 1),)
    assert RewardObserver(1, robots_per_arena=4).pairs == ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))
    assert len(RewardObserver(1, robots_per_arena=32).pairs) == 32 * 31 // 2


def test_two_pairs_dance_at_once_and_each_robot_gets_its_own_da():
    scene = arena(4, [(dance(LEFT), (0, 2)), (dance(RIGHT, circle_s=6.0), (3, 1))])
    times, judged = run_arenas(scene)
    left, right = pair_events(times, judged, 0, (0, 2)), pair_events(times, judged, 0, (1, 3))
    assert [e[1:] for e in left] == [(OUTCOME_DANCE, LEFT, 1.0)]
    # (1, 3) holds robots (3, 1) of the scene: the same dance seen from the other robot, so the same sense
    assert [e[1:] for e in right] == [(OUTCOME_DANCE, RIGHT, 1.0)]
    assert left[0][0] == right[0][0]                  # both dances judged on the same tick
    for other in ((0, 1), (0, 3), (1, 2), (2, 3)):
        assert pair_events(times, judged, 0, other) == []
    robot_da = np.array([j.robot_da[0] for j in judged])
    pair_da = np.array([j.pair_da[0] for j in judged])
    q = judged[0].pairs
    np.testing.assert_array_equal(robot_da[:, 0], pair_da[:, q.index((0, 2))])
    np.testing.assert_array_equal(robot_da[:, 2], pair_da[:, q.index((0, 2))])
    np.testing.assert_array_equal(robot_da[:, 1], pair_da[:, q.index((1, 3))])
    np.testing.assert_array_equal(robot_da[:, 3], pair_da[:, q.index((1, 3))])
    assert robot_da.sum() == 4.0                      # one reward to each of the four robots


def test_a_crash_between_two_robots_while_a_third_dances_with_a_fourth():
    scene = arena(4, [(head_on(back_at=99), (2, 0)), (dance(LEFT), (1, 3))])
    times, judged = run_arenas(scene)
    assert [e[1:] for e in pair_events(times, judged, 0, (0, 2))] == [(OUTCOME_CRASH, 0, -0.5)]
    assert [e[1:] for e in pair_events(times, judged, 0, (1, 3))] == [(OUTCOME_DANCE, LEFT, 1.0)]
    robot_da = np.array([j.robot_da[0] for j in judged])
    assert sorted(robot_da[:, 0][robot_da[:, 0] != 0]) == [-0.5] == sorted(robot_da[:, 2][robot_da[:, 2] != 0])
    assert sorted(robot_da[:, 1][robot_da[:, 1] != 0]) == [1.0] == sorted(robot_da[:, 3][robot_da[:, 3] != 0])


def test_a_robot_judged_in_two_pairs_gets_the_sum_of_their_da():
    # robots 0 and 2 drive into robot 1 from both sides and stay in contact; 0 and 2 meet but never touch
    seq = head_on(back_at=99)                         # (T, 2, 3): robot 0 from -x, robot 1 from +x
    poses = np.zeros((len(seq), 3, 3))
    poses[:, 0] = seq[:, 0]
    poses[:, 1] = [seq[-1, 0, 0] + 2 * RADIUS + 0.001, 0.0, math.pi]   # standing where robot 0 stops, touching
    poses[:, 2] = seq[:, 0] * [-1, 1, 1] + [2 * poses[0, 1, 0], 0, math.pi]   # robot 0 mirrored about robot 1
    times, judged = run_arenas(poses)
    crash_01 = pair_events(times, judged, 0, (0, 1))
    crash_12 = pair_events(times, judged, 0, (1, 2))
    assert [e[1] for e in crash_01] == [OUTCOME_CRASH] and crash_01 == crash_12
    assert pair_events(times, judged, 0, (0, 2)) == []
    at = [j for t, j in zip(times, judged) if round(t, 6) == crash_01[0][0]][0]
    np.testing.assert_array_equal(at.robot_da[0], [-0.5, -1.0, -0.5])


def test_a_pair_among_others_is_judged_as_it_is_alone():
    scenes = [dance(LEFT), dance(RIGHT), head_on(), oblique_crash(LEFT), pass_by(0.03, seconds=20),
              circle_still_partner(), dance(LEFT, circle_s=4.0), far_apart()]
    n = 150
    _, outcome, direction, da = run(*[fit(s, n) for s in scenes])
    placed = [(0, 5), (3, 1), (2, 6), (4, 7)]         # four scenes per arena of 8 robots, in shuffled slots
    times, judged = run_arenas(*[arena(8, list(zip(scenes[a:a + 4], placed)), n) for a in (0, 4)])
    for s in range(len(scenes)):
        k, q = s // 4, judged[0].pairs.index(tuple(sorted(placed[s % 4])))
        # robots swapped (3, 1): the joining line turns the same way seen from either end
        np.testing.assert_array_equal([j.pair_outcome[k, q] for j in judged], outcome[:, s])
        np.testing.assert_array_equal([j.pair_direction[k, q] for j in judged], direction[:, s])
        np.testing.assert_array_equal([j.pair_da[k, q] for j in judged], da[:, s])
    assert sum(j.pair_outcome.astype(bool).sum() for j in judged) == np.count_nonzero(outcome)


def test_two_robots_per_arena_keep_the_per_arena_fields_and_robot_da_repeats_them():
    scenes = [dance(LEFT), head_on(), pass_by(0.03, seconds=20)]
    n = min(len(s) for s in scenes)
    obs = RewardObserver(len(scenes), TaskParams(repeat_dance_s=0.1), TICK, robots_per_arena=2)
    poses = np.stack([fit(s, n) for s in scenes], axis=1)
    for k, p in enumerate(poses):
        judged = obs.update(k * TICK, p)
        assert judged.pairs == ((0, 1),)
        assert judged.da.shape == judged.outcome.shape == judged.interacting.shape == (len(scenes),)
        np.testing.assert_array_equal(judged.pair_da[:, 0], judged.da)
        np.testing.assert_array_equal(judged.robot_da.ravel(), np.repeat(judged.da, 2))
    assert obs.pair_interacting.shape == (len(scenes), 1)


def test_per_arena_fields_refuse_several_pairs():
    judged = RewardObserver(2, robots_per_arena=3).update(0.0, np.arange(18.0).reshape(2, 3, 3))
    assert judged.pair_da.shape == judged.pair_outcome.shape == (2, 3) and judged.robot_da.shape == (2, 3)
    for name in ("da", "outcome", "direction", "interacting"):
        with pytest.raises(ValueError, match=f"read pair_{name}"):
            getattr(judged, name)
    with pytest.raises(ValueError, match="robots_per_arena must be an integer >= 2"):
        RewardObserver(1, robots_per_arena=1)
    with pytest.raises(ValueError, match=r"\(1, 3, 3\).*got \(1, 2, 3\)"):
        RewardObserver(1, robots_per_arena=3).update(0.0, np.zeros((1, 2, 3)))
