"""Writing experiment outputs: atomic JSON/CSV, resolved configuration, versions."""
from __future__ import annotations

import csv
import io
import json
import platform
import sys
from importlib import metadata
from pathlib import Path

from controller.state_io import atomic_write_bytes

PACKAGES = ("epuck-transmission", "numpy", "numba", "matplotlib", "pymunk", "eclipse-zenoh")


def versions() -> dict:
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def write_json(path: Path, data) -> None:
    atomic_write_bytes(path, (json.dumps(data, indent=2, sort_keys=False) + "\n").encode())


def write_csv(path: Path, header: list[str], rows) -> None:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    atomic_write_bytes(path, buf.getvalue().encode())


def directions(choice: str, n: int) -> list[str]:
    """"R", "L", or "both" (run i gets R for even i and L for odd i: half of each) for n runs."""
    if choice == "both":
        return ["R" if i % 2 == 0 else "L" for i in range(n)]
    return [choice] * n


def few_responses(counts, needed: int, what: str) -> str | None:
    """A warning when some of the runs' ``what`` rests on fewer than ``needed`` responses (None: all have enough)."""
    short = sum(n < needed for n in counts)
    if not short:
        return None
    return (f"{what} of {short} of {len(counts)} learner(s) rest on fewer than {needed} responses (the rolling window "
            "of thesis §4.2.1): too few to measure it; use a longer --t-learn")


def command_line() -> str:
    return " ".join(["python -m chains", *sys.argv[1:]])
