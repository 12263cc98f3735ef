"""Populations of agents in one arena (thesis §7.7.2): horizontal and vertical transmission.

N agents wander one arena; any two that meet are judged by the reward observer from poses alone
(every pair of robots, each robot's DA its own), and learning never stops. Each agent lives
``lifetime_s`` (the thesis's 2 * t_learn); ages are staggered so that one agent is replaced every
lifetime / N, by a naive learner placed by the spawn policy:

- ``random``: on a random free spot of the arena, facing a random way;
- ``edge``: on a random free spot near a wall, facing into the arena;
- ``replace``: where the old agent's robot stands (its brain is overwritten in place, as in a
  physical lab, §7.7.4).

There is no global reset. An agent decouples from a dance on its own (docs/populations.md,
"Natural decoupling"): after ``dance_max_s`` of continuous detection (t_reset, the time after which
the thesis's two-agent arenas are reset) it ignores what it detects for ``release_s`` and walks on,
still avoiding what it bumps into.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from controller.agent import Decoupling
from controller.behaviours import ActionParams
from controller.epuck import BODY_RADIUS_M
from controller.params import BrainParams
from controller.state import NeuralState

from .observer import TaskParams
from .population_rigs import PopulationArenas, in_process_rig

TICK_S = 0.1
SPAWNS = ("random", "replace", "edge")
WALL_MARGIN_M = 0.10       # spawn points keep this far from the walls (centre) ...
SPAWN_CLEARANCE_M = 0.20   # ... and this far from every other robot (centre to centre)
EDGE_BAND_M = 0.25         # "edge": the centre within this band along the walls


def default_arena(n_agents: int) -> tuple[float, float]:
    """An arena of 1 m² per agent (the isolated pairs' 2 m × 2 m for 4 agents): density fixed."""
    side = round(math.sqrt(n_agents), 3)
    return side, side


@dataclass(frozen=True)
class PopulationConfig:
    n_agents: int = 10
    arena_size: tuple | None = None       # m; None: default_arena(n_agents)
    lifetime_s: float = 24 * 60.0         # 2 * t_learn (thesis §5.1: learner for t_learn, then teacher)
    duration_s: float = 3600.0
    spawn: str = "random"
    experts: tuple = ()                   # (("R", k), ("L", k)): the first agents, rule-based experts
    dance_max_s: float = 15.0             # continuous detection after which an agent decouples (t_reset)
    release_s: float = 5.0                # ... and ignores what it detects for this long
    sample_s: float = 30.0                # the population's state is sampled this often
    rolling: int = 10                     # an agent's preference: the majority of its last 10 responses
    domain_radius_m: float = 0.5          # agents closer than this are neighbours (domains, borders)
    task: TaskParams | None = None        # None: the pairs' task (chains.pair.PAIR_TASK)
    action: ActionParams = field(default_factory=ActionParams)

    def __post_init__(self) -> None:
        def need(ok, message):
            if not ok:
                raise ValueError(f"population: {message}")
        need(isinstance(self.n_agents, int) and self.n_agents >= 2, "--agents must be at least 2")
        need(self.spawn in SPAWNS, f"--spawn must be one of {', '.join(SPAWNS)}, got {self.spawn!r}")
        for name in ("lifetime_s", "duration_s", "dance_max_s", "release_s", "sample_s"):
            value = getattr(self, name)
            need(math.isfinite(value) and value > 0 and abs(value / TICK_S - round(value / TICK_S)) < 1e-6,
                 f"{name} must be a positive whole number of 0.1 s ticks, got {value!r}")
        n_experts = sum(k for _, k in self.experts)
        need(all(d in ("R", "L") and k >= 0 for d, k in self.experts), "--experts takes R:k,L:k")
        need(n_experts <= self.n_agents, f"{n_experts} experts do not fit among {self.n_agents} agents")
        w, h = self.arena
        need(w * h >= self.n_agents * math.pi * SPAWN_CLEARANCE_M ** 2 and min(w, h) > 4 * WALL_MARGIN_M,
             f"an arena of {w} m × {h} m is too small for {self.n_agents} agents")

    @property
    def arena(self) -> tuple[float, float]:
        return tuple(self.arena_size) if self.arena_size else default_arena(self.n_agents)

    @property
    def decoupling(self) -> Decoupling:
        return Decoupling(self.dance_max_s, self.release_s, TICK_S)


@dataclass
class AgentRecord:
    """One agent's life (an agent is a brain on a robot, ``slot``, between its birth and death)."""
    agent: int
    slot: int
    kind: str
    seed: int
    born_s: float
    died_s: float | None = None
    responses: list = field(default_factory=list)    # (t_s, letter)
    dance_ticks: int = 0
    crashes: int = 0
    wall_ticks: int = 0
    majority_at_birth: str | None = None               # the adults' shared preference when it was born

    def preference(self, rolling: int) -> str | None:
        """The majority letter of its last ``rolling`` responses (None before 3 responses or on a tie)."""
        last = [x for _, x in self.responses[-rolling:]]
        if len(last) < 3:
            return None
        counts = {d: last.count(d) for d in "RLN"}
        best = max(counts.values())
        top = [d for d, c in counts.items() if c == best]
        return top[0] if len(top) == 1 else None


@dataclass
class Population:
    config: PopulationConfig
    seed: int
    agents: list                      # AgentRecord, in order of birth
    samples: list                     # dicts: t_s and the adults' shares, domains, border
    snapshots: list                   # (t_s, slot, agent, x, y, heading, age_s, preference, adult)
    interactions: list                # (t_s, agent_i, agent_j, "dance" | "crash")
    final_state: NeuralState | None = None
    stopped: str | None = None        # why the rig stopped before config.duration_s (a lab robot, a bus node)
    ran_s: float | None = None        # the time run (config.duration_s unless stopped)


def _free_spot(rng, config, others, edge: bool):
    w, h = config.arena
    for _ in range(2000):
        if edge:
            side = rng.integers(4)
            along = rng.uniform(WALL_MARGIN_M, (w if side < 2 else h) - WALL_MARGIN_M)
            depth = rng.uniform(WALL_MARGIN_M, EDGE_BAND_M)
            x, y = [(along, depth), (along, h - depth), (depth, along), (w - depth, along)][side]
            heading = math.atan2(h / 2 - y, w / 2 - x)          # into the arena
        else:
            x, y = rng.uniform(WALL_MARGIN_M, w - WALL_MARGIN_M), rng.uniform(WALL_MARGIN_M, h - WALL_MARGIN_M)
            heading = rng.uniform(-math.pi, math.pi)
        if all(math.hypot(x - ox, y - oy) >= SPAWN_CLEARANCE_M for ox, oy in others):
            return float(x), float(y), float(heading)
    raise RuntimeError("no free spot for a new agent: the arena is too crowded")


def agent_seed(seed: int, agent: int) -> int:
    return seed * 1_000_003 + agent


DANCE_GAP_S = 1.0          # a pair's rewarded ticks this close together are one dance (docs/metrics.md)


@njit(cache=True)
def _count_wall_contacts(poses, w, h, r, ticks):
    """One more tick on each robot within ``r`` of a wall of the w x h arena."""
    for i in range(poses.shape[0]):
        x, y = poses[i, 0], poses[i, 1]
        if x < r or y < r or x > w - r or y > h - r:
            ticks[i] += 1


class _Run:
    """The bookkeeping of one population run over a rig: lifetimes, spawning, records, samples."""

    def __init__(self, config: PopulationConfig, seed: int, params: BrainParams, rig):
        n = config.n_agents
        self.config, self.seed, self.params, self.rig = config, int(seed), params, rig
        if config.spawn != "replace" and not rig.can_place:
            raise ValueError(f"population: {rig.name} cannot move robots; a newcomer there is a new brain on a robot "
                             f"where it stands: use --spawn replace, not {config.spawn}")
        self.rng = np.random.default_rng([self.seed, 16])
        kinds = [d for d, k in config.experts for _ in range(k)]
        kinds += ["learner"] * (n - len(kinds))
        self.lifetime = round(config.lifetime_s / TICK_S)
        self.n_ticks = round(config.duration_s / TICK_S)
        # staggered ages: slot i is i / n of a lifetime old at the start, so one agent dies every lifetime / n
        self.born = np.array([-round(i * self.lifetime / n) for i in range(n)], dtype=np.int64)
        self.records = [AgentRecord(i, i, kinds[i], agent_seed(self.seed, i), self.born[i] * TICK_S) for i in range(n)]
        self.current = list(range(n))                # agent on each slot
        spots = []
        for i in range(n):
            spots.append(_free_spot(self.rng, config, [s[:2] for s in spots], edge=False))
        rig.start(config, self.seed, params, kinds, [agent_seed(self.seed, i) for i in range(n)],
                  spots if rig.can_place else [])
        n_pairs = n * (n - 1) // 2
        self.last_kind = [None] * n_pairs            # each pair's last verdict and its time (dance onsets)
        self.last_t = np.full(n_pairs, -np.inf)
        self.samples, self.snapshots, self.interactions = [], [], []
        from .observer import robot_pairs
        self.pairs = robot_pairs(n)
        self._wall_r = BODY_RADIUS_M + 0.005
        self._wall_ticks = np.zeros(n, dtype=np.int64)   # each slot's wall-contact ticks since its agent's birth
        self._next_death = int(self.born.min()) + self.lifetime

    # ---- one tick ------------------------------------------------------------
    def tick(self, k: int) -> None:
        config = self.config
        t = round((k + 1) * TICK_S, 6)
        poses = self.rig.step()
        self._wall_contacts(poses)
        due = k + 1 < self.n_ticks and k + 1 >= self._next_death       # at the end, the old live
        sample = (k + 1) % round(config.sample_s / TICK_S) == 0
        if due or sample or k + 1 == self.n_ticks:
            self._log(*self.rig.collect())
        if sample:
            self.sample(t, k + 1, poses)
        if due:
            self._replace_the_old(k + 1, t, poses)

    def _log(self, events, outcomes) -> None:
        for t, slot, letter in events:
            self.records[self.current[slot]].responses.append((t, letter))
        for t, p, kind in outcomes:
            i, j = self.pairs[p]
            a, b = self.records[self.current[i]], self.records[self.current[j]]
            if kind == "dance":
                a.dance_ticks += 1
                b.dance_ticks += 1
                if self.last_kind[p] != "dance" or t - self.last_t[p] > DANCE_GAP_S + 1e-9:
                    self.interactions.append((t, a.agent, b.agent, "dance"))
            else:
                a.crashes += 1
                b.crashes += 1
                self.interactions.append((t, a.agent, b.agent, "crash"))
            self.last_kind[p], self.last_t[p] = kind, t

    def _wall_contacts(self, poses) -> None:
        (w, h), r = self.config.arena, self._wall_r
        _count_wall_contacts(np.asarray(poses, dtype=np.float64), float(w), float(h), r, self._wall_ticks)

    def end_lives(self, slots) -> None:
        """The wall contacts counted on ``slots`` go to their agents' records (before a newcomer, at the end)."""
        for slot in slots:
            self.records[self.current[slot]].wall_ticks += int(self._wall_ticks[slot])
            self._wall_ticks[slot] = 0

    def population(self, state, stopped: str | None = None, ran_s: float | None = None) -> "Population":
        """The run's record, ``state`` the learners' neural states at its end."""
        self.end_lives(range(self.config.n_agents))
        return Population(self.config, self.seed, self.records, self.samples, self.snapshots, self.interactions, state,
                          stopped, self.config.duration_s if ran_s is None else ran_s)

    def _replace_the_old(self, k: int, t: float, poses) -> None:
        dying = np.flatnonzero(k - self.born >= self.lifetime)
        self.end_lives(dying)
        for slot in dying:
            old = self.records[self.current[slot]]
            old.died_s = t
            agent = len(self.records)
            new = AgentRecord(agent, int(slot), "learner", agent_seed(self.seed, agent), t,
                              majority_at_birth=self.majority())
            self.records.append(new)
            self.current[slot] = agent
            self.born[slot] = k
            place = None
            if self.config.spawn != "replace":
                others = [tuple(poses[j, :2]) for j in range(self.config.n_agents) if j != slot]
                place = _free_spot(self.rng, self.config, others, edge=self.config.spawn == "edge")
                poses = poses.copy()
                poses[slot] = place
            self.rig.replace(int(slot), "learner", new.seed, place)
            for p, (i, j) in enumerate(self.pairs):      # a newcomer's first dance is a new interaction
                if slot in (i, j):
                    self.last_kind[p] = None
        self._next_death = int(self.born.min()) + self.lifetime

    # ---- measures ------------------------------------------------------------
    def adults(self, k: int) -> list[int]:
        """Slots whose agent is a learner that has learnt for at least half a lifetime (t_learn) in this run
        (the first agents' staggered ages only set when they die: they start naive). Experts are not
        counted: their direction is given, not learnt."""
        return [s for s in range(self.config.n_agents)
                if k - max(self.born[s], 0) >= self.lifetime // 2 and self.records[self.current[s]].kind == "learner"]

    def majority(self) -> str | None:
        prefs = [self.records[self.current[s]].preference(self.config.rolling) for s in range(self.config.n_agents)]
        prefs = [p for p in prefs if p in ("R", "L")]
        if not prefs:
            return None
        r = prefs.count("R")
        return "R" if r > len(prefs) - r else "L" if r < len(prefs) - r else None

    def sample(self, t: float, k: int, poses) -> None:
        from .population_metrics import domains

        config = self.config
        prefs = {}
        adults = self.adults(k)
        for s in range(config.n_agents):
            rec = self.records[self.current[s]]
            prefs[s] = rec.preference(config.rolling)
            self.snapshots.append((t, s, rec.agent, float(poses[s, 0]), float(poses[s, 1]), float(poses[s, 2]),
                                   round((k - self.born[s]) * TICK_S, 6), prefs[s], s in adults))
        shares = {d: (sum(prefs[s] == d for s in adults) / len(adults)) if adults else None for d in "RLN"}
        found = domains(poses[:, :2], [prefs[s] for s in range(config.n_agents)], adults, config.domain_radius_m)
        self.samples.append({"t_s": t, "adults": len(adults), **{f"share_{d}": shares[d] for d in "RLN"}, **found})


def run_population(config: PopulationConfig = PopulationConfig(), seed: int = 0, brain_params: BrainParams | None = None,
                   progress=None, world=None, rig=None) -> Population:
    """Run one population for config.duration_s. ``rig``: where its robots are (default in process, on
    ``world``: a backend with config.n_agents robots in one arena, default a simulator made here;
    chains.population_bus has the bus's and a lab's). The same seed gives the same population on every rig
    that can run it in lockstep (in process, --bus)."""
    from .pair import PAIR_BRAIN

    rig = rig if rig is not None else in_process_rig(config, seed, world)
    run = _Run(config, seed, PAIR_BRAIN if brain_params is None else brain_params, rig)
    step = max(1, round(config.sample_s / TICK_S))
    stopped, k = None, 0
    try:
        for k in range(run.n_ticks):
            run.tick(k)
            if progress is not None and (k + 1) % step == 0:
                progress(step)
        k = run.n_ticks
    except rig.failures as exc:      # what was recorded before the stop is kept, and said to be incomplete
        stopped = f"{rig.name} stopped at t = {k * TICK_S:.1f} s of {config.duration_s:g} s: {exc}"
    state = None
    try:
        if stopped:
            run._log(*rig.collect())
        state = rig.finish()
    except rig.failures as exc:
        stopped = stopped or f"{rig.name} stopped at the end: {exc}"
    return run.population(state, stopped, round(k * TICK_S, 6))



def run_populations(config: PopulationConfig, seeds, brain_params: BrainParams | None = None, batch: int = 1,
                    workers: int = 1, progress=None) -> list[Population]:
    """One population per seed, ``batch`` of them at a time in one world (BatchedPopulations), the batches over
    ``workers`` processes; each the population run_population(config, seed) gives alone."""
    from .executors import executor

    seeds = [int(s) for s in seeds]
    batches = [seeds[i:i + batch] for i in range(0, len(seeds), max(1, batch))]
    with executor(workers) as (pool, _):
        if pool is None:
            done = [_run_batch(config, b, brain_params) for b in batches]
        else:
            done = list(pool.map(_run_batch, [config] * len(batches), batches, [brain_params] * len(batches)))
    out = [pop for b in done for pop in b]
    if progress is not None:
        progress(len(out))
    return out


def _run_batch(config: PopulationConfig, seeds, brain_params=None) -> list[Population]:
    """The populations of ``seeds`` as the arenas of one world (chains.population_rigs)."""
    from .pair import PAIR_BRAIN

    params = PAIR_BRAIN if brain_params is None else brain_params
    rigs = PopulationArenas(config, seeds).rigs
    runs = [_Run(config, seed, params, rig) for seed, rig in zip(seeds, rigs)]
    for k in range(runs[0].n_ticks):
        for run in runs:
            run.tick(k)
    return [run.population(rig.finish()) for run, rig in zip(runs, rigs)]
