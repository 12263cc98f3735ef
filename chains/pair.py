"""Isolated learner-expert pairs (thesis §4.2): learning time and success rate.

Every run is one arena of a simulated world: an expert (agent0, R or L) and a
learner (agent1) start facing each other, out of sensor range (thesis
Fig. 4.9a), and are put back there every t_reset. The reward observer judges
each interaction from the two robots' poses only and delivers DA to both.
All runs step together as one batch (one pymunk space, one brain batch).
"""
from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field

import numpy as np

from controller.agent import Agents
from controller.behaviours import ActionParams
from controller.kernels import EVENT_L, EVENT_NULL, EVENT_R
from controller.params import BrainParams
from sim_backend.backend import SimBackend

from .observer import OUTCOME_CRASH, OUTCOME_DANCE, RewardObserver, TaskParams

LETTER = {EVENT_R: "R", EVENT_L: "L", EVENT_NULL: "N"}
TICK_S = 0.1

# Calibrated on the thesis's pair results (docs/model.md, "The isolated-pair calibration";
# evidence in docs/pair-calibration-notes.md). The reward server rewards every tick while a dance
# holds, judged over a 0.6 s window; the brain's dy unit and noise differ from the vat's, because no
# single set of constants reproduces both the vat and the pair results in this model.
PAIR_TASK = TaskParams(repeat_dance_s=TICK_S, dance_window_s=0.6, dance_bearing_deg=20.0, dance_heading_deg=10.0)
PAIR_BRAIN = BrainParams(dy_time_unit_s=0.05, noise_reference="fixed", noise_reference_power=0.1)


@dataclass(frozen=True)
class PairConfig:
    t_learn_s: float = 12 * 60.0
    t_reset_s: float = 15.0
    learning: bool = True
    arena_size: tuple = (2.0, 2.0)       # m; large enough that walls are rarely met within an episode
    start_separation: float = 0.25       # m between the robots' centres at each reset (gap 18 cm > IR range)
    success_window: int = 10             # success = rolling mean of the last 10 responses
    final_window_s: float = 120.0        # final success = mean success over the last 2 minutes
    task: TaskParams = PAIR_TASK
    action: ActionParams = field(default_factory=ActionParams)
    # A probe, off in every experiment (docs/reproduction.md, "Crashes that last"): after a judged crash
    # the pair stalls (wheels at zero) until the episode's reset, as Stage stalls colliding robots, and
    # the crash is punished again every tick for the first crash_stall_s of the stall.
    crash_stall_s: float = 0.0
    # Readings of the reward delivery the thesis allows, off by default (docs/model.md, "Readings of the reward
    # delivery"; in-process only): DA reaches the brains this long after the observer's judgement (the vat's
    # "delayed reward of an actual task", §4.1.3) ...
    da_delay_s: float = 0.0
    # ... and DA latched: the last judged value is held, every tick, until the next message (the observer's
    # next judgement, or the end of the interaction, when it sends 0), as a ROS topic's last value is.
    da_latch: bool = False

    def __post_init__(self) -> None:
        if not (self.da_delay_s >= 0 and abs(self.da_delay_s / TICK_S - round(self.da_delay_s / TICK_S)) < 1e-6):
            raise ValueError(f"PairConfig.da_delay_s must be a non-negative multiple of {TICK_S} s, "
                             f"got {self.da_delay_s!r}")


@dataclass
class PairRun:
    seed: int
    expert: str
    responses: list = field(default_factory=list)   # (t_s, episode, letter) of every learner response
    agent0_responses: list = field(default_factory=list)   # the same for agent0 (expert or teacher)
    meetings: list = field(default_factory=list)    # (episode, t_s) of each episode's first observed interaction
    outcomes: list = field(default_factory=list)    # (t_s, episode, "dance" | "crash" | "stall", da)
    episode_success: list = field(default_factory=list)   # (t_end_s, success or None) after each episode
    episode_weights: list = field(default_factory=list)   # weights at each episode end
    agent0_episode_weights: list = field(default_factory=list)   # agent0's, when it has a brain (a teacher)
    final_success: float | None = None
    final_weights: np.ndarray | None = None


def in_process_only(config: PairConfig) -> None:
    """The crash-stall probe and the delivery readings live in run_pairs' loop; the bus and lab paths lack them."""
    for name in ("crash_stall_s", "da_delay_s", "da_latch"):
        if getattr(config, name):
            raise ValueError(f"{name} is an option of the in-process simulation; --bus and --lab runs do not support it")


class Delivery:
    """What the brains receive, tick by tick, of the DA the observer judges (PairConfig.da_latch, da_delay_s).

    Latched: a judged value is held until the next message, i.e. until another value is judged or the
    interaction ends (the observer then sends 0) or the episode is reset. Delayed: every value arrives
    da_delay_s after it was judged, across resets too (the brain does not know the robots were moved).
    By default it passes the judged DA through unchanged.
    """

    def __init__(self, n_pairs: int, config: PairConfig):
        self.latch = config.da_latch
        self.latched = np.zeros(n_pairs)
        self.line = np.zeros((round(config.da_delay_s / TICK_S), n_pairs))   # a ring of the last judged values
        self.head = 0

    def reset(self) -> None:
        self.latched[:] = 0.0

    def __call__(self, da: np.ndarray, interacting: np.ndarray) -> np.ndarray:
        if self.latch:
            self.latched[:] = np.where(da != 0, da, np.where(interacting, self.latched, 0.0))
            da = self.latched.copy()
        if len(self.line):
            judged, da = da, self.line[self.head].copy()
            self.line[self.head] = judged
            self.head = (self.head + 1) % len(self.line)
        return da


def make_world(seeds, config: PairConfig) -> SimBackend:
    """The simulated world of a batch of runs: one arena per run, seeded by the run's seed."""
    return SimBackend(n_arenas=len(seeds), robots_per_arena=2, arena_size=config.arena_size, arena_seeds=list(seeds))


def start_poses(config: PairConfig) -> tuple[tuple, tuple]:
    w, h = config.arena_size
    half = config.start_separation / 2
    return (w / 2 - half, h / 2, 0.0), (w / 2 + half, h / 2, math.pi)


def brain_row(agents: Agents, robot: int):
    """Row in the brain batch of robot ``robot``, or None if it has no brain."""
    rows = np.flatnonzero(agents.learner_idx == robot)
    return int(rows[0]) if rows.size else None


def agent1_brain_row(agents: Agents, run: int):
    """Row in the brain batch of run ``run``'s agent1 (robot 2 * run + 1), or None if it has no brain."""
    return brain_row(agents, 2 * run + 1)


def success_series(responses, expert, episode_ends, window: int):
    """Rolling success after each episode: share of the last `window` responses equal to the expert's.

    ``expert`` None (no expert in the pair): success is undefined (None).
    """
    if expert is None:
        return [(t_end, None) for t_end in episode_ends]
    out = []
    times = [t for t, _, _ in responses]                 # responses are logged in time order
    for t_end in episode_ends:
        k = bisect_right(times, t_end)
        past = [x for _, _, x in responses[max(0, k - window):k]]
        out.append((t_end, (sum(x == expert for x in past) / len(past)) if past else None))
    return out


@dataclass
class EpisodeRecording:
    """What one arena did during one episode, tick by tick (for rendering)."""
    run: int
    episode: int
    t: list = field(default_factory=list)
    poses: list = field(default_factory=list)       # (2, 3) per tick
    ir: list = field(default_factory=list)          # (2, 8) raw per tick
    behaviour: list = field(default_factory=list)   # (2,) codes per tick
    outcome: list = field(default_factory=list)     # observer outcome per tick


def agent_layout(seeds, experts, partners=None) -> tuple[list, list, list]:
    """Run seeds, the kind of every robot (agent0, agent1 per run) and every agent's seed."""
    seeds = [int(s) for s in seeds]
    experts = list(experts)
    if len(experts) != len(seeds) or not set(experts) <= {"R", "L", "learner"}:
        raise ValueError("experts must give 'R', 'L' or 'learner' for every seed")
    partners = ["learner"] * len(seeds) if partners is None else list(partners)
    kinds = [k for e, p in zip(experts, partners) for k in (e, p)]
    agent_seeds = [s for seed in seeds for s in (2 * seed + 1, seed)]   # the learner's brain is keyed by the run seed
    return seeds, kinds, agent_seeds


def tick_counts(config: PairConfig) -> tuple[int, int]:
    """Ticks of the whole run and of one episode."""
    n_ticks = round(config.t_learn_s / TICK_S)
    reset_every = round(config.t_reset_s / TICK_S)
    if n_ticks < 1 or reset_every < 1 or abs(n_ticks * TICK_S - config.t_learn_s) > 1e-6:
        raise ValueError("t_learn and t_reset must be positive multiples of 0.1 s")
    return n_ticks, reset_every


def finish_runs(runs, episode_ends, config: PairConfig) -> None:
    """Success after each episode and final success (mean over the last final_window_s)."""
    t_end = round(config.t_learn_s / TICK_S) * TICK_S
    for run in runs:
        target = run.expert if run.expert in ("R", "L") else None
        run.episode_success = success_series(run.responses, target, episode_ends, config.success_window)
        tail = [s for t, s in run.episode_success if t > t_end - config.final_window_s and s is not None]
        run.final_success = float(np.mean(tail)) if tail else None


def run_pairs(seeds, experts, config: PairConfig = PairConfig(), brain_params: BrainParams | None = None,
              progress=None, record=(), partners=None, initial_state=None, world=None) -> tuple[list[PairRun], Agents]:
    """Run every (seed, expert) pair for config.t_learn_s; ``record`` lists (run, episode) to record.

    ``experts`` gives agent0's kind per run: "R"/"L" (a rule-based expert) or "learner" (a teacher
    with a brain, as in transmission chains). ``partners`` gives agent1's kind ("learner" by
    default, or "R"/"L" for expert-expert checks); responses are logged for agent1. Success is
    counted against agent0's direction when it is an expert (None otherwise). ``initial_state``
    (a NeuralState with one row per brain, in robot order) replaces the brains' fresh state.
    ``world``: any backend with two robots per run, ``place`` and true poses (default: a simulator
    made here; e.g. a ``controller.remote.BusBackend`` to a world served over the bus).
    """
    seeds, kinds, agent_seeds = agent_layout(seeds, experts, partners)
    n = len(seeds)
    n_ticks, reset_every = tick_counts(config)
    brain_params = PAIR_BRAIN if brain_params is None else brain_params
    world = world if world is not None else make_world(seeds, config)
    agents = Agents(kinds, agent_seeds, learning=config.learning, brain_params=brain_params,
                    action_params=config.action)
    if initial_state is not None:
        agents.brain.restore(initial_state)
    observer = RewardObserver(n, config.task, TICK_S)
    expert_pose, learner_pose = start_poses(config)
    runs = [PairRun(seed=s, expert=k) for s, k in zip(seeds, kinds[::2])]
    da_robots = np.zeros(2 * n)
    episode_ends = []
    recordings = {(r, e): EpisodeRecording(r, e) for r, e in record}
    runs_recorded = {r for r, _ in record}

    stalled = np.zeros(n, dtype=bool)
    stall_ticks = np.zeros(n, dtype=np.int64)
    punish_ticks = round(config.crash_stall_s / TICK_S)
    delivery = Delivery(n, config)
    met = np.zeros(n, dtype=bool)

    def reset_all():
        stalled[:] = False
        stall_ticks[:] = 0
        delivery.reset()
        met[:] = False
        for k in range(n):
            world.place(2 * k, expert_pose)
            world.place(2 * k + 1, learner_pose)
        agents.reset_body()
        observer.reset()
        world.stop()

    for tick in range(n_ticks):
        if tick % reset_every == 0:
            reset_all()
        episode = tick // reset_every
        raw = world.read_proximity()
        wheels = agents.tick(raw, da_robots)
        if punish_ticks:
            wheels = np.where(np.repeat(stalled, 2)[:, None], 0.0, wheels)
        world.set_wheel_speeds(wheels)
        world.advance(TICK_S)
        t = round((tick + 1) * TICK_S, 6)
        events = agents.events
        for i in np.flatnonzero(events):
            log = runs[i // 2].responses if i % 2 else runs[i // 2].agent0_responses
            log.append((t, episode, LETTER[int(events[i])]))
        judged = observer.update(t, world.poses().reshape(n, 2, 3))
        da = judged.da
        if punish_ticks:
            held = stalled & (judged.outcome != OUTCOME_CRASH) & (stall_ticks < punish_ticks)
            da = np.where(held, config.task.da_punish, da)
            stall_ticks[stalled] += 1
            stalled |= judged.outcome == OUTCOME_CRASH
            for k in np.flatnonzero(held):
                runs[k].outcomes.append((t, episode, "stall", float(da[k])))
        da = delivery(da, judged.interacting)
        for k in np.flatnonzero(judged.interacting & ~met):
            runs[k].meetings.append((episode, t))
        met |= judged.interacting
        da_robots = np.repeat(da, 2)
        if runs_recorded:
            poses = world.poses()
            for k in runs_recorded:
                rec = recordings.get((k, episode))
                if rec is not None:
                    rec.t.append(t)
                    rec.poses.append(poses[2 * k: 2 * k + 2].copy())
                    rec.ir.append(raw[2 * k: 2 * k + 2].copy())
                    rec.behaviour.append(agents.behaviour[2 * k: 2 * k + 2].copy())
                    rec.outcome.append(int(judged.outcome[k]))
        for k in np.flatnonzero(judged.outcome):
            kind = "dance" if judged.outcome[k] == OUTCOME_DANCE else "crash" if judged.outcome[k] == OUTCOME_CRASH else "?"
            runs[k].outcomes.append((t, episode, kind, float(judged.da[k])))
        if (tick + 1) % reset_every == 0 or tick + 1 == n_ticks:
            episode_ends.append(t)
            if agents.brain is not None:
                w = agents.brain.state.w
                for k, run in enumerate(runs):
                    row = agent1_brain_row(agents, k)
                    if row is not None:
                        run.episode_weights.append(w[row].copy())
                    row0 = brain_row(agents, 2 * k)
                    if row0 is not None:
                        run.agent0_episode_weights.append(w[row0].copy())
        if progress is not None:
            progress(1)

    finish_runs(runs, episode_ends, config)
    for k, run in enumerate(runs):
        if run.episode_weights:
            run.final_weights = agents.brain.state.w[agent1_brain_row(agents, k)].copy()
    agents.recordings = [recordings[key] for key in record]
    return runs, agents


def episode_responses(run: PairRun, n_episodes: int) -> list:
    """The learner's first response in each episode (None where it gave none)."""
    first = {}
    for t, ep, x in run.responses:
        first.setdefault(ep, x)
    return [first.get(ep) for ep in range(n_episodes)]
