"""Reading finished `run thesis` programmes: their sub-experiment summaries and the records in them."""
from __future__ import annotations

import json
from pathlib import Path

from .chain import chains_from_records


class ProgrammeError(Exception):
    """A directory that is not a readable `run thesis` programme."""


def load_programme(path: Path) -> dict:
    """Every sub-experiment summary of one `run thesis` directory, by sub-folder name."""
    path = Path(path)
    files = sorted(path.glob("*/summary.json")) + sorted(path.glob("*/*/summary.json")) if path.is_dir() else []
    found = {}
    for f in files:
        try:
            found[f.parent.relative_to(path).as_posix()] = json.loads(f.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise ProgrammeError(f"{f}: not a readable summary ({e})") from None
    if not found:
        raise ProgrammeError(f"{path}: no sub-experiment summary.json found (is this a `run thesis --out` directory?)")
    return found


def chain_sets(programmes, name):
    """Per programme: the chains of sub-experiment ``name`` (empty where it is missing)."""
    return [chains_from_records(p[name]["chains"]) if name in p else [] for p in programmes]


def pooled_discovery_times(programmes, name) -> list[float | None]:
    """Every pair's discovery time of emergence sub-experiment ``name``, over all programmes that have it."""
    return [t for p in programmes if name in p for t in discovery_times(p[name])]


def discovery_times(summary) -> list[float | None]:
    """Each pair's discovery time in seconds (None: never) from an emergence summary."""
    return [p["discovered_s"] for p in summary["pairs"]]


def run_seeds(summary) -> set:
    """The seeds of a sub-experiment's runs (its chains, pairs or runs; else its --seed)."""
    items = summary.get("runs") or summary.get("chains") or summary.get("pairs") or []
    seeds = {r["seed"] for r in items if isinstance(r, dict) and isinstance(r.get("seed"), int)}
    return seeds or ({summary["seed"]} if isinstance(summary.get("seed"), int) else set())


def _flat(config, prefix: str = "") -> dict:
    if not isinstance(config, dict):
        return {prefix: config}
    out = {}
    for key, value in config.items():
        if prefix or key != "workers":          # where the runs executed does not change their numbers
            out.update(_flat(value, f"{prefix}{key}."))
    return {k.rstrip("."): v for k, v in out.items()}


def config_differences(a: dict, b: dict) -> list[str]:
    """``key: value in a / value in b`` for every configuration value two summaries do not share."""
    fa, fb = _flat(a.get("config") or {}), _flat(b.get("config") or {})
    return [f"{k}: {fa.get(k, '–')} / {fb.get(k, '–')}" for k in sorted(set(fa) | set(fb)) if fa.get(k) != fb.get(k)]


def pooling_problems(programmes, names) -> tuple[list[str], list[str]]:
    """(runs counted twice, configurations mixed) between every two programmes, as sentences.

    The same seed with the same configuration is the same run (runs are deterministic): pooling it
    twice doubles n and narrows every interval without adding any evidence.
    """
    twice, mixed = [], []
    for j in range(len(programmes)):
        for i in range(j):
            for sub in sorted(set(programmes[i]) & set(programmes[j])):
                a, b = programmes[i][sub], programmes[j][sub]
                if differences := config_differences(a, b):
                    mixed.append(f"{names[i]} and {names[j]} differ in {sub}: {'; '.join(differences)}")
                elif shared := run_seeds(a) & run_seeds(b):
                    twice.append(f"{names[j]} repeats {len(shared)} run(s) of {names[i]} in {sub} "
                                 f"(seeds {min(shared)}..{max(shared)}, same configuration)")
    return twice, mixed
