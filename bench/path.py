"""Path-map benchmark: a 10-cycle walk onto a 500-point path; arclength methods compared.

Figures: map_ms (path map of 10 cycles onto a 500-control-point path, target < 50 ms),
and for forward differencing vs chord-length reparameterisation: build + lookup time and
the maximum position error at 10 000 arclengths against a dense reference table.
`--json`: the last line of stdout is one JSON object with these figures.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path as FsPath

import numpy as np

ROOT = FsPath(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from test_path_walk import STRIDE, walk_clip  # noqa: E402

from nodes.anim.path import CHORD, FORWARD, ArclengthMap, Path  # noqa: E402
from nodes.editing.path_map import map_to_path  # noqa: E402


def wavy_path(n: int = 500, cycles: int = 10) -> Path:
    """A meandering path exactly `cycles` strides long."""
    t = np.linspace(0.0, 1.0, n)
    pts = np.stack([0.8 * np.sin(2 * np.pi * 3 * t) * np.minimum(1.0, 5 * t), 10.0 * t], axis=1)
    length = ArclengthMap(Path(pts), FORWARD, 200_000).length
    return Path(pts * (cycles * STRIDE / length))


def best_of(fn, repeat: int = 7) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times) * 1000.0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    cycle = walk_clip(1.0)
    path = wavy_path()
    m = map_to_path(cycle, path)
    cycles = int(m.cycle.max()) + 1
    map_ms = best_of(lambda: map_to_path(cycle, Path(path.points)))

    ref = ArclengthMap(Path(path.points), FORWARD, 2_000_000)
    s = np.linspace(0.0, ref.length, 10_000)
    truth, _ = ref.at(s)
    figures: dict[str, float] = {"map_ms": map_ms, "cycles": cycles,
                                 "frames": m.clip.n_frames, "path_points": 500,
                                 "path_length_m": ref.length}
    for name, method in (("forward", FORWARD), ("chord", CHORD)):
        for samples in (2048,):
            def run(method: str = method, samples: int = samples) -> np.ndarray:
                return ArclengthMap(Path(path.points), method, samples).at(s)[0]

            ms = best_of(run)
            err = float(np.linalg.norm(run() - truth, axis=1).max())
            figures[f"{name}_ms"] = ms
            figures[f"{name}_max_error_m"] = err
    lookup_f = ArclengthMap(Path(path.points), FORWARD, 2048)
    lookup_c = ArclengthMap(Path(path.points), CHORD, 2048)
    lookup_f.at(s[:2])
    lookup_c.at(s[:2])
    figures["forward_lookup_ms"] = best_of(lambda: lookup_f.at(s))
    figures["chord_lookup_ms"] = best_of(lambda: lookup_c.at(s))

    print(f"path map: {cycles} cycles, {m.clip.n_frames} frames onto a 500-point path "
          f"({ref.length:.2f} m): {map_ms:.1f} ms (target < 50 ms)")
    for name in ("forward", "chord"):
        print(f"{name:8s} 2048-sample table: build+10k lookups {figures[name + '_ms']:.2f} ms, "
              f"lookups alone {figures[name + '_lookup_ms']:.2f} ms, "
              f"max position error {figures[name + '_max_error_m'] * 1000:.4f} mm")
    if args.json:
        print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
