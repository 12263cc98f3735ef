"""Progress bars for long runs (tqdm on stderr; silent when asked)."""
from __future__ import annotations

from contextlib import contextmanager

from tqdm import tqdm


@contextmanager
def progress_bar(total: int, description: str, enabled: bool = True, unit: str = "tick"):
    bar = tqdm(total=total, desc=description, unit=unit, unit_scale=True, mininterval=0.5,
               disable=not enabled, dynamic_ncols=True, leave=False)
    try:
        yield bar.update
    finally:
        bar.close()
