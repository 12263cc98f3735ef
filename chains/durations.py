"""Parsing durations on the command line: 90s, 12m, 1.5h, or plain seconds."""
from __future__ import annotations

import argparse
import math

TICK_S = 0.1      # every duration is a whole number of control ticks (chains.pair.tick_counts)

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
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"{text!r}: a duration must be positive and finite")
    if not math.isfinite(value / TICK_S):
        raise argparse.ArgumentTypeError(f"{text!r}: too long a duration to count in 0.1 s control ticks")
    if value < TICK_S or abs(round(value / TICK_S) * TICK_S - value) > 1e-6:
        raise argparse.ArgumentTypeError(f"{text!r}: a duration must be a whole number of 0.1 s control ticks")
    return value


def seconds_list(text: str) -> list[float]:
    values = [seconds(part) for part in text.split(",") if part.strip()]
    if not values:
        raise argparse.ArgumentTypeError(f"{text!r}: give at least one duration")
    if len(set(values)) < len(values):
        raise argparse.ArgumentTypeError(f"{text!r}: a duration is given twice (its results would share a folder)")
    return values


def label(value_s: float) -> str:
    return f"{value_s / 60:g}m" if value_s >= 60 and value_s % 60 == 0 else f"{value_s:g}s"
