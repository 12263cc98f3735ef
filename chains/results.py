"""Writing experiment outputs: atomic JSON/CSV, the summary header (toolkit, revision, command, configuration)."""
from __future__ import annotations

import csv
import io
import json
import platform
import subprocess
import sys
from functools import cache
from importlib import metadata
from pathlib import Path

from controller.state_io import atomic_write_bytes

TOOLKIT = "epuck-transmission"
PACKAGES = (TOOLKIT, "numpy", "numba", "matplotlib", "pymunk", "eclipse-zenoh")


def versions() -> dict:
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _git_describe(source: Path) -> str | None:
    if not (source / ".git").exists():
        return None
    try:
        done = subprocess.run(["git", "-C", str(source), "describe", "--always", "--dirty", "--tags"],
                              capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    if done.returncode != 0:
        return None
    return done.stdout.strip() or None


def _direct_url_commit() -> str | None:
    """The commit an installation from a repository recorded (PEP 610 direct_url.json: ``vcs_info.commit_id``)."""
    try:
        record = json.loads(metadata.distribution(TOOLKIT).read_text("direct_url.json") or "null")
        return str(record["vcs_info"]["commit_id"])
    except (metadata.PackageNotFoundError, ValueError, KeyError, TypeError):
        return None


@cache
def revision() -> str | None:
    """The toolkit's source revision: ``git describe --always --dirty --tags`` of the source tree it runs from,
    else the commit a ``pip install git+URL`` recorded (PEP 610); None when neither tells. Never raises."""
    try:
        return _git_describe(Path(__file__).resolve().parents[1]) or _direct_url_commit()
    except Exception:            # a revision is a courtesy of the header; it never stops a run
        return None


def toolkit() -> dict:
    """The toolkit's version and source revision (None: unknown)."""
    return {"version": versions()[TOOLKIT], "revision": revision()}


def header(experiment: str, command: str | None, config: dict) -> dict:
    """The first fields of every summary.json: what ran (experiment, toolkit version and source revision, the
    command line that asked for it, None from Python) and with what (the resolved configuration, versions)."""
    return {"experiment": experiment, "toolkit": toolkit(), "command": command, "config": config,
            "versions": versions()}


HEADER_FIELDS = ("toolkit", "command", "versions")     # what differs between two runs of the same experiment file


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


def command_line(argv=None) -> str:
    """The command line of ``python -m chains ARGV`` (default: this process's arguments)."""
    return " ".join(["python -m chains", *(sys.argv[1:] if argv is None else argv)])
