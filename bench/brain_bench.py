"""Brain throughput benchmark: agent-steps/s of controller.brain.Brain on one core.

    python bench/brain_bench.py [--repeats 7] [--seconds 0.5] [--no-reward] [--json]

One agent-step is one Euler step of one agent (a tick is params.steps_per_tick
steps). Input pattern: the vat stimulus (proximity 5 ticks on, 5 off) and a
dopamine delivery every 30 ticks (+1 for even agents, -0.5 for odd ones), with
learning on. --no-reward delivers dopamine once, before the warm-up only, so
the measured ticks see d decayed to subnormal floats (an extinction/test phase).
JIT compilation and the first WARMUP ticks are excluded. A script, not a test.
"""
import os

for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse, json, statistics, sys, time  # noqa: E401,E402

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from controller.brain import Brain  # noqa: E402
from controller.kernels import brain_tick  # noqa: E402

SIZES = (1, 64, 1024)
GOALS = {1: 50_000, 1024: 2_000_000}   # agent-steps/s; 1 agent: 500x real time (100 steps = 1 s)
PERIOD = 30                            # the input pattern repeats every 30 ticks
WARMUP = 1500                          # ticks; > 1380, when d = 1 has decayed to a subnormal float


def inputs(n, reward=True):
    """One period of (proximity, da) per tick, and the da of the first warm-up tick."""
    da_value = np.where(np.arange(n) % 2 == 0, 1.0, -0.5)
    zero = np.zeros(n)
    da_last = da_value if reward else zero
    return [(np.full(n, t % 10 < 5), da_last if t == PERIOD - 1 else zero) for t in range(PERIOD)], da_value


def warm_up(b, run, first_da):
    b.tick(np.zeros(b.n_agents, dtype=bool), first_da)
    run(WARMUP)                        # JIT (cache load or compile) and the learning state settle


def kernel_args(b, proximity, da):
    """Exactly the arguments Brain.tick passes to kernels.brain_tick."""
    s = b.state
    return (s.y, s.w, s.w_init, s.c, s.d, s.rng, s.noise, s.behaviour, s.engaged,
            proximity, da, b.learning, b._consts, s.ticks, b._events)


def timed(fn, calls):
    t0 = time.perf_counter()
    fn(calls)
    return time.perf_counter() - t0


def calibrate(fn, seconds):
    """Number of calls (a multiple of PERIOD) that takes about ``seconds``."""
    calls = PERIOD
    while (dt := timed(fn, calls)) < 0.05:
        calls *= 4
    return max(PERIOD, int(calls * seconds / dt) // PERIOD * PERIOD)


def brain_loop(b, pattern):
    def run(calls):
        tick = b.tick
        for t in range(calls):
            tick(*pattern[t % PERIOD])
    return run


def kernel_loop(arg_sets):
    def run(calls):
        for t in range(calls):
            brain_tick(*arg_sets[t % PERIOD])
    return run


def summary(values):
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--seconds", type=float, default=0.5, help="time budget of one repeat")
    ap.add_argument("--no-reward", action="store_true", help="no dopamine after the warm-up")
    ap.add_argument("--json", action="store_true", help="print one JSON line instead of a table")
    args = ap.parse_args(argv)
    reward = not args.no_reward

    out = {"repeats": args.repeats, "seconds": args.seconds, "reward": reward, "throughput": {}}
    for n in SIZES:
        b = Brain(seeds=range(n), learning=True)
        pattern, first_da = inputs(n, reward)
        run = brain_loop(b, pattern)
        warm_up(b, run, first_da)
        calls = calibrate(run, args.seconds)
        row = summary([n * b.params.steps_per_tick * calls / timed(run, calls) for _ in range(args.repeats)])
        row["ticks_per_repeat"] = calls
        if n in GOALS:
            row.update(goal=GOALS[n], ratio=row["median"] / GOALS[n], met=row["median"] >= GOALS[n])
        out["throughput"][str(n)] = row

    # Single agent: latency of one Brain.tick, split into Python shell, numba dispatch, compiled work.
    b = Brain(seeds=[0], learning=True)
    pattern, first_da = inputs(1, reward)
    arg_sets = [kernel_args(b, prox, da) for prox, da in pattern]
    # a zero-agent call (every per-agent array sliced to length 0) costs only the dispatch
    empty = [tuple(a[:0] if isinstance(a, np.ndarray) and a.shape[:1] == (1,) else a for a in args_)
             for args_ in arg_sets]
    loops = {"tick": brain_loop(b, pattern), "kernel": kernel_loop(arg_sets), "dispatch": kernel_loop(empty)}
    warm_up(b, loops["tick"], first_da)
    calls = calibrate(loops["tick"], args.seconds / 3)
    samples = {k: [] for k in loops}
    for _ in range(args.repeats):                     # interleaved, so drift hits all three alike
        for k, fn in loops.items():
            samples[k].append(timed(fn, calls) / calls * 1e6)
    us = {k: statistics.median(v) for k, v in samples.items()}
    out["latency_us"] = {
        "brain_tick": us["tick"],
        "kernel_call": us["kernel"],
        "python_shell": us["tick"] - us["kernel"],
        "numba_dispatch": us["dispatch"],
        "compiled_work": us["kernel"] - us["dispatch"],
    }

    if args.json:
        return print(json.dumps(out))
    print(f"Brain agent-steps/s, one core, median of {args.repeats} repeats (~{args.seconds}s each)"
          + ("" if reward else ", no reward"))
    print(f"{'agents':>7} {'median':>12} {'min':>12} {'max':>12} {'goal':>12} {'ratio':>7}  met")
    for n, r in out["throughput"].items():
        goal = f"{r['goal']:>12,} {r['ratio']:>7.2f}  {'yes' if r['met'] else 'NO'}" if "goal" in r else ""
        print(f"{n:>7} {r['median']:>12,.0f} {r['min']:>12,.0f} {r['max']:>12,.0f} {goal}")
    print("\nOne Brain.tick, 1 agent (median, microseconds):")
    for k, v in out["latency_us"].items():
        print(f"  {k:<15} {v:8.2f}")


if __name__ == "__main__":
    main()
