"""Parsing durations on the command line: 90s, 12m, 1.5h, or plain seconds."""
from __future__ import annotations

import argparse

UNITS = {"s": 1.0, "m": 60.0, "min": 60.0, "h": 3600.0}


def seconds(text: str) -> float:
    raw = text.strip().lower()
    for unit in sorted(UNITS, key=len, reverse=True):
        if raw.endswith(unit):
            number, factor = raw[: -len(unit)], UNITS[unit]
            break
    else:
        number, factor = raw, 1.0
    try:
        value = float(number) * factor
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a duration (examples: 90s, 12m, 1h)") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text!r}: a duration must be positive")
    return value


def seconds_list(text: str) -> list[float]:
    return [seconds(part) for part in text.split(",") if part.strip()]


def label(value_s: float) -> str:
    return f"{value_s / 60:g}m" if value_s >= 60 and value_s % 60 == 0 else f"{value_s:g}s"
