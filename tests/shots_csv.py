"""Write a batch shots CSV (`shot` + one column per `node.param`), for tests and benchmarks."""

from __future__ import annotations

import csv
from pathlib import Path


def write_shots(path: Path, shots: dict[str, dict[str, str]]) -> Path:
    cols = sorted({c for o in shots.values() for c in o})
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["shot", *cols])
        for name, o in shots.items():
            w.writerow([name, *(o.get(c, "") for c in cols)])
    return path
