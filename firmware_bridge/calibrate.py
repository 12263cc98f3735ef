"""IR calibration, written into the robot's TOML file ``[calibration]`` table (only those lines change).

Baseline: read N proximity samples with nothing in range, keep the per-sensor median, write it as
``ir_baseline``. Partner (``--partner``): a second robot is placed facing this one's front at known
gaps (shell to shell); the median front reading at each gap is the robot-to-robot curve
(``ir_partner_curve``), and the reading at the gap where the simulator's robot detects its partner
(``sim_detection_gap()``) becomes ``ir_partner_threshold``, so the robot detects its partner where
the simulated one does. When that reading is lost in the noise the threshold is not written and
the error says to use another perception.

The median, not the mean: one sample with a hand or a reflection in it does not move it.
tomllib only reads, so the key is written by a text edit of the ``[calibration]`` table, checked by
re-parsing (every other value must be unchanged), then written atomically (temp file + os.replace).
"""
from __future__ import annotations

import os
import re
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np

from .config import ConfigError

KEY = "ir_baseline"
_TABLE = re.compile(r"^\s*\[\s*calibration\s*\]\s*(#.*)?$")
_ANY_TABLE = re.compile(r"^\s*\[")
PARTNER_GAPS_M = (0.0, 0.005, 0.01, 0.015, 0.02, 0.03, 0.04, 0.05, 0.06, 0.08)
NOISE_SIGMAS = 3.0          # a threshold must stand this many noise sds above the no-partner reading


class PartnerNotSeen(ConfigError):
    """The robot's IR does not see its partner at the simulator's detection gap."""


def _assign(key: str):
    return re.compile(r"^(\s*)" + re.escape(key) + r"\s*=")


def baseline(samples) -> list[int]:
    """Per-sensor median of (samples, 8) readings, as ints in 0..4095."""
    samples = np.asarray(samples, dtype=np.float64)
    if samples.ndim != 2 or samples.shape[1] != 8 or len(samples) == 0:
        raise ValueError(f"need (samples, 8) readings, got shape {samples.shape}")
    return np.clip(np.rint(np.median(samples, axis=0)), 0, 4095).astype(int).tolist()


def measure(driver, n: int, interval_s: float = 0.05) -> np.ndarray:
    """n proximity readings, interval_s apart (the firmware refreshes proximity about every 4 ms)."""
    rows = []
    for i in range(n):
        rows.append(driver.proximity())
        if i + 1 < n:
            time.sleep(interval_s)
    return np.stack(rows)


def sim_detection_gap() -> float:
    """The shell-to-shell gap (m) at which the simulator's e-puck, facing another head-on, reads the
    controller's threshold on its front sensors (noise-free, the partner reflecting as a wall)."""
    from controller.proximity import DEFAULT_THRESHOLD
    from controller.epuck import BODY_RADIUS_M
    from sim_backend import ir

    r = BODY_RADIUS_M

    def front(gap):
        poses = np.array([[[0.5, 0.5, 0.0], [0.5 + 2 * r + gap, 0.5, np.pi]]])
        return float(ir.raw_from_distance(ir.ray_distances(poses, (2.0, 1.0), r)[0, 0, [0, 7]], 0.0).max())
    lo, hi = 0.0, 0.2
    for _ in range(50):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if front(mid) > DEFAULT_THRESHOLD else (lo, mid)
    return round(lo, 4)


def front_reading(samples) -> tuple[float, float]:
    """Median and sd over samples of the larger front reading (ps0, ps7)."""
    front = np.asarray(samples, dtype=np.float64)[:, [0, 7]].max(axis=1)
    return float(np.median(front)), float(np.std(front))


def partner_curve(driver, place, samples: int, gaps=PARTNER_GAPS_M, baseline=None, interval_s: float = 0.05):
    """``place(gap)`` puts the partner at that gap (None: takes it away); returns (curve, no-partner
    (median, sd)): the curve is [gap_m, median front counts] per gap, baseline subtracted."""
    floor = np.zeros(8) if baseline is None else np.asarray(baseline, dtype=np.float64)

    def reading():
        return front_reading(np.clip(measure(driver, samples, interval_s) - floor, 0, 4095))
    place(None)
    alone = reading()
    curve = []
    for gap in sorted(gaps):
        place(gap)
        curve.append([float(gap), round(reading()[0], 1)])
    place(None)
    return curve, alone


def partner_threshold(curve, alone, gap_m: float) -> int | None:
    """The curve's counts at ``gap_m``; None when they do not stand clear of the no-partner noise."""
    gaps, counts = np.array(curve, dtype=np.float64).T
    at = float(np.interp(gap_m, gaps, counts))
    noise = alone[0] + NOISE_SIGMAS * max(alone[1], 1.0)
    return int(round(at)) if at > noise else None


def _value_end(lines: list[str], start: int) -> tuple[int, str]:
    """The line where the array assigned on lines[start] closes, and the comment after it (or "")."""
    value = lines[start].split("=", 1)[1]
    if not value.lstrip().startswith("["):
        return start, value[value.index("#"):].rstrip("\r\n") if "#" in value else ""
    depth = 0
    for i in range(start, len(lines)):
        text = lines[i] if i > start else lines[i].split("=", 1)[1]
        for j, ch in enumerate(text):
            if ch == "#":
                break
            depth += (ch == "[") - (ch == "]")
            if ch == "]" and depth == 0:
                rest = text[j + 1:]
                comment = rest[rest.index("#"):].rstrip("\n") if "#" in rest else ""
                return i, comment
    raise ConfigError("the array is not closed")


def _toml(value) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(float(value)) if isinstance(value, float) else str(int(value))


def set_ir_baseline(text: str, values: list[int], source: str = "<text>") -> str:
    """Return ``text`` with [calibration] ir_baseline = values; everything else byte for byte as it was."""
    return set_calibration(text, KEY, [int(v) for v in values], source)


def set_calibration(text: str, key: str, value, source: str = "<text>") -> str:
    """Return ``text`` with [calibration] key = value (an int, a float or a list of them, nested
    lists included); everything else byte for byte as it was."""
    KEY, _ASSIGN = key, _assign(key)
    before = _parse(text, source)
    calib = before.get("calibration")
    if calib is not None and not isinstance(calib, dict):
        raise ConfigError(f"{source}: calibration: is not a table; add {KEY} by hand")
    lines = text.splitlines(keepends=True)
    new_line = f"{KEY} = {_toml(value)}"
    header = next((i for i, line in enumerate(lines) if _TABLE.match(line)), None)
    if header is None:
        if calib is not None:     # written as dotted keys or an inline table: no safe text edit
            raise ConfigError(f"{source}: calibration: not written as a [calibration] table; add {KEY} by hand")
        sep = "" if not text or text.endswith("\n") else "\n"
        out = text + sep + f"\n[calibration]\n{new_line}\n"
    else:
        end = next((i for i in range(header + 1, len(lines)) if _ANY_TABLE.match(lines[i])), len(lines))
        found = next((i for i in range(header + 1, end) if _ASSIGN.match(lines[i])), None)
        newline = "\r\n" if lines[header].endswith("\r\n") else "\n"
        if found is not None:
            last, comment = _value_end(lines, found)
            indent = _ASSIGN.match(lines[found]).group(1)
            tail = lines[last][len(lines[last].rstrip("\r\n")):] or newline
            lines[found:last + 1] = [indent + new_line + (f"   {comment}" if comment else "") + tail]
        else:
            at = end
            while at > header + 1 and not lines[at - 1].strip():
                at -= 1                      # after the table's last line, before the blank lines
            if at and not lines[at - 1].endswith("\n"):
                lines[at - 1] += newline
            lines.insert(at, new_line + newline)
        out = "".join(lines)
    after = _parse(out, source)
    expected = dict(before, calibration=dict(calib or {}, **{KEY: value}))
    if after != expected:
        raise ConfigError(f"{source}: {KEY}: the text edit would change other values; add {KEY} by hand")
    return out


def _parse(text: str, source: str) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from None


def write_ir_baseline(path, values: list[int]) -> None:
    write_calibration(path, {KEY: [int(v) for v in values]})


def write_calibration(path, values: dict) -> None:
    """Set each [calibration] key of ``values`` in the file, atomically: a crash leaves the old file
    or the new one, never half of one."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from None
    out = text
    for key, value in values.items():
        out = set_calibration(out, key, value, source=str(path))
    mode = path.stat().st_mode & 0o7777
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(out.encode("utf-8"))
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
