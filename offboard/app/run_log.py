"""The offboard run log: one JSON object per line (plans, estimates, timings, events).

JSON lines because a notebook reads them in one call (`pandas.read_json(path, lines=True)`) and a crash loses at
most the last line. Arrays are written as lists; the `kind` field says what a record is.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import IO, Any

import numpy as np

# Event texts analysis reads back (experiments/metrics.py): the first cycle that flies a plan, on the vehicle clock.
MISSION_START_EVENT = "mission start"


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return np.round(value, 6).tolist()
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return round(v, 6) if math.isfinite(v) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


class RunLog:
    """Owns one JSON-lines file (or nothing, with ``path=None``): appends records, flushes, closes. Converts numpy
    values to plain JSON; decides nothing about what is logged."""

    def __init__(self, path: Path | None) -> None:
        self.path = path
        self._fh: IO[str] | None = None
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = path.open("w", encoding="utf-8")

    def write(self, kind: str, **fields: Any) -> None:
        if self._fh is None:
            return
        record = {"kind": kind, **{k: _plain(v) for k, v in fields.items()}}
        self._fh.write(json.dumps(record, separators=(",", ":")) + "\n")

    def flush(self) -> None:
        if self._fh is not None:
            self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def read_run_log(path: Path) -> list[dict[str, Any]]:
    with Path(path).open(encoding="utf-8") as fh:
        return [json.loads(line) for line in fh if line.strip()]
