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
