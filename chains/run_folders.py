"""Output folders of experiments: checked before any work, never overwritten, never half-written.

A run that cannot resume (vat, pair, emergence) computes into a hidden sibling folder and renames it
to ``--out`` when every file is written, so ``--out`` is either absent or complete; an interrupted run
leaves nothing there. A resumable run (chain, long-chain, thesis) works in ``--out`` itself, claimed
by its ``run.json`` (the run's arguments); its ``summary.json`` is written last, after every file it
lists. Any folder that holds something else is refused, with what to do instead.
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

from controller.state_io import _umask, atomic_write_bytes

from .results import write_json

RUN_RECORD = "run.json"
STAGING = ".incomplete-"       # <parent>/.<name>.incomplete-XXXX while a run is being written


class RunFolderError(Exception):
    """An output folder that cannot take this run; the message says why and what to do."""


def check_writable(out: Path, label: str | None = None) -> None:
    """Refuse, before any computation, an --out folder that is a file or lies where nothing can be written
    (``label`` names it in the error; default ``--out OUT``)."""
    label = label or f"--out {out}"
    if out.exists() and not out.is_dir():
        raise RunFolderError(f"{label}: {out} is a file, not a directory")
    ancestor = out
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise RunFolderError(f"{label}: {ancestor} is a file, not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise RunFolderError(f"{label}: cannot write in {ancestor} (permission denied)")


def _field(path: Path, *keys):
    try:
        data = json.loads(path.read_text())
        for key in keys:
            data = data[key]
        return data
    except (OSError, ValueError, KeyError, TypeError):
        return None


def describe(out: Path) -> str:
    """What a non-empty output folder holds, in words."""
    if finished := _field(out / "summary.json", "experiment"):
        return f"the result of `run {finished}`"
    if started := _field(out / RUN_RECORD, "args", "experiment"):
        return f"a `run {started}` run"
    return f"{sum(1 for _ in out.iterdir())} file(s) of something else"


def refuse_unless_empty(out: Path) -> None:
    if out.is_dir() and any(out.iterdir()):
        raise RunFolderError(f"--out {out}: already holds {describe(out)}; results are never overwritten: "
                             "write to another --out, or delete that folder first")


def read_record(out: Path) -> dict:
    path = out / RUN_RECORD
    try:
        record = json.loads(path.read_text())
        if not isinstance(record, dict) or not isinstance(record.get("args"), dict):
            raise ValueError("no 'args' object")
        return record
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise RunFolderError(f"{path}: not a readable run record ({exc}); "
                             "it cannot be resumed: use another --out") from None


def _comparable(run_args: dict) -> dict:
    """Arguments as compared between a run and the run a folder holds (--clock-scale once defaulted to 1)."""
    return {k: v for k, v in run_args.items() if not (k == "clock_scale" and v in (None, 1.0))}


@contextmanager
def claimed(out: Path, record: dict, files: dict[str, bytes] | None = None):
    """A resumable run works in ``out`` (``claim``), ``files`` (name -> bytes) written beside its record when it
    claims the folder; if it fails before writing anything else (a bad lab config, say), the folder it created goes
    again. An interrupt keeps it: `resume` can start it."""
    files = files or {}
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    claim(out, record)
    for name, data in files.items():
        if not (out / name).exists():
            atomic_write_bytes(out / name, data)
    try:
        yield out
    except (Exception, SystemExit):
        if created and {p.name for p in out.iterdir()} <= {RUN_RECORD, *files}:
            shutil.rmtree(out, ignore_errors=True)
        raise


def claim(out: Path, record: dict) -> None:
    """Let a resumable run work in ``out``: empty (the record is written), or holding this very run."""
    if (out / RUN_RECORD).exists():
        if _comparable(read_record(out)["args"]) != _comparable(record["args"]):
            raise RunFolderError(f"--out {out}: holds a different run ({out / RUN_RECORD}); use another --out, or "
                                 f"`python -m chains resume {out}` to continue it")
        return
    refuse_unless_empty(out)
    write_json(out / RUN_RECORD, record)


@contextmanager
def staged(out: Path):
    """Yield a hidden sibling folder to write the run into; rename it to ``out`` once the block completes,
    remove it if the block fails or is interrupted."""
    refuse_unless_empty(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{out.name}{STAGING}", dir=out.parent))
    try:
        os.chmod(work, 0o777 & ~_umask())
        yield work
        if out.is_dir():
            refuse_unless_empty(out)          # something appeared there while the run computed
            out.rmdir()
        os.rename(work, out)
    finally:
        if work.exists():
            shutil.rmtree(work, ignore_errors=True)
