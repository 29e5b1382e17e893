"""Editing benchmark: interpolate + timing curve + fine-tune + exaggerate on a 17-joint,
1,000-frame clip (target < 20 ms for the four), and the chain's re-evaluation through the
engine after changing one timing slope.

    python bench/editing.py [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from test_editing_data import DATASETS, editing_registry, poseset_from_channels, walk_channels  # noqa: E402,I001

from nodegraph import Graph  # noqa: E402
from nodes.editing.exaggerate import exaggerate_clip  # noqa: E402
from nodes.editing.fine_tune import fine_tune_clip  # noqa: E402
from nodes.editing.interpolate import interpolate_poses, keys_timing  # noqa: E402
from nodes.anim.timing import TimingControls, retime_clip  # noqa: E402
from nodes.editing.timing_curve import timing_for_clip  # noqa: E402

N_FRAMES, STEP = 1000, 9  # keys 0, 9, ..., 999: 112 keyframes, 1,000 output frames
TARGET_MS = 20.0


def poses(keyed: bool = False):
    frames = np.arange(0, N_FRAMES, STEP)
    root, ch = walk_channels(frames)
    return poseset_from_channels(frames, root, ch, keyed)


def best_ms(fn, repeats: int) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best * 1e3, out


def pure_chain(repeats: int) -> dict[str, float]:
    ps = poses()
    n_int = len(ps) - 1
    slopes = tuple(1.0 + 0.5 * np.sin(np.arange(n_int)))
    t_i, clip = best_ms(lambda: interpolate_poses(ps), repeats)
    tm = keys_timing(ps.frames, 30.0, 30.0, clip.n_frames)

    def timing():
        curve = timing_for_clip(clip, TimingControls(slopes), tm)
        return curve, retime_clip(clip, curve)

    t_t, (curve, retimed) = best_ms(timing, repeats)
    t_f, tuned = best_ms(lambda: fine_tune_clip(retimed, ps, curve, "peaks"), repeats)
    t_e, out = best_ms(lambda: exaggerate_clip(tuned.clip, 1.5, "z", "", "mean"), repeats)
    assert out.n_frames == N_FRAMES and len(ps.skeleton) == 17
    return {"interpolate_ms": t_i, "timing_ms": t_t, "fine_tune_ms": t_f,
            "exaggerate_ms": t_e, "chain_ms": t_i + t_t + t_f + t_e,
            "restored": tuned.report["restored"]}


def engine_chain(repeats: int) -> dict[str, float]:
    DATASETS["bench"] = poses(keyed=True)
    g = Graph(editing_registry())
    g.add_node("test.poses", "src", {"name": "bench"})
    g.add_node("editing.interpolate", "interp")
    g.add_node("editing.timing_curve", "timing")
    g.add_node("editing.fine_tune", "fine")
    g.add_node("editing.exaggerate", "exag")
    for a, b in [("src.poses", "interp.poses"), ("interp.clip", "timing.clip"),
                 ("interp.timing", "timing.timing"), ("timing.clip", "fine.clip"),
                 ("src.poses", "fine.poses"), ("timing.timing", "fine.timing"),
                 ("fine.clip", "exag.clip")]:
        g.connect(a, b)
    t0 = time.perf_counter()
    g.evaluate("exag.clip")
    first = (time.perf_counter() - t0) * 1e3
    best = float("inf")
    for r in range(repeats):
        g.set_param("timing", "slopes", {"450": 1.5 + 0.1 * r})
        g.reset_stats()
        t0 = time.perf_counter()
        g.evaluate("exag.clip")
        best = min(best, time.perf_counter() - t0)
    stats = g.stats
    assert stats["interp"]["evals"] == 0 and stats["exag"]["evals"] == 1
    return {"engine_first_ms": first, "engine_slope_edit_ms": best * 1e3,
            "engine_slope_edit_nodes": sum(1 for s in stats.values() if s["evals"])}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true", help="last line: one JSON object")
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args(argv)
    figures = {"frames": N_FRAMES, "joints": 17, "keyframes": len(range(0, N_FRAMES, STEP)),
               "target_ms": TARGET_MS}
    figures.update(pure_chain(args.repeats))
    figures.update(engine_chain(args.repeats))
    for k, v in figures.items():
        print(f"{k:>26}: {v:.3f}" if isinstance(v, float) else f"{k:>26}: {v}")
    print(f"{'within target':>26}: {figures['chain_ms'] < TARGET_MS}")
    if args.json:
        print(json.dumps({k: round(v, 4) if isinstance(v, float) else v
                          for k, v in figures.items()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
