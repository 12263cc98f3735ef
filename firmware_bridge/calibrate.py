"""IR baseline calibration: read N proximity samples with nothing in range, keep the per-sensor median,
write it into the robot's TOML file as ``[calibration] ir_baseline`` (only that line changes).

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
_ASSIGN = re.compile(r"^(\s*)" + KEY + r"\s*=")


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
    raise ConfigError(f"{KEY}: the array is not closed")


def set_ir_baseline(text: str, values: list[int], source: str = "<text>") -> str:
    """Return ``text`` with [calibration] ir_baseline = values; everything else byte for byte as it was."""
    before = _parse(text, source)
    calib = before.get("calibration")
    if calib is not None and not isinstance(calib, dict):
        raise ConfigError(f"{source}: calibration: is not a table; add {KEY} by hand")
    lines = text.splitlines(keepends=True)
    new_line = f"{KEY} = [{', '.join(str(int(v)) for v in values)}]"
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
    expected = dict(before, calibration=dict(calib or {}, **{KEY: list(values)}))
    if after != expected:
        raise ConfigError(f"{source}: {KEY}: the text edit would change other values; add {KEY} by hand")
    return out


def _parse(text: str, source: str) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from None


def write_ir_baseline(path, values: list[int]) -> None:
    """Edit the file in place, atomically: a crash leaves the old file or the new one, never half of one."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from None
    out = set_ir_baseline(text, values, source=str(path))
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
