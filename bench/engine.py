"""Engine benchmark: per-node overhead, edit locality, keyed speed-up, early cutoff.

    python bench/engine.py [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import engine_nodes  # noqa: E402

from nodegraph import Graph  # noqa: E402


def build_chain(n: int) -> Graph:
    g = Graph(engine_nodes.registry())
    g.add_node("test.const", "n0", {"value": 1.0})
    for i in range(1, n):
        g.add_node("test.add", f"n{i}", {"offset": 1.0})
        g.connect(f"n{i-1}.out", f"n{i}.a")
    return g


def overhead_us_per_node(n: int = 1000, repeats: int = 5) -> float:
    best = float("inf")
    for _ in range(repeats):
        g = build_chain(n)
        t0 = time.perf_counter()
        g.evaluate(f"n{n-1}.out")
        best = min(best, time.perf_counter() - t0)
    return best / n * 1e6


def edit_last_vs_first(n: int = 200) -> dict[str, float]:
    g = build_chain(n)
    g.evaluate(f"n{n-1}.out")
    times = {}
    for which, node in (("last", f"n{n-1}"), ("first", "n1")):
        samples = []
        for k in range(5):
            g.set_param(node, "offset", 2.0 + k)
            t0 = time.perf_counter()
            g.evaluate(f"n{n-1}.out")
            samples.append(time.perf_counter() - t0)
        times[which] = min(samples)
    return {"edit_last_s": times["last"], "edit_first_s": times["first"],
            "edit_last_vs_first": times["last"] / times["first"]}


def _work_for_1ms() -> int:
    a = np.random.default_rng(0).random((120, 120))
    t0 = time.perf_counter()
    for _ in range(20):
        a = a @ a / 120.0
    per = (time.perf_counter() - t0) / 20
    return max(1, round(0.001 / per))


def _keyed_chain(keys: int, depth: int, work: int) -> tuple[Graph, dict[str, float], str]:
    g = Graph(engine_nodes.registry())
    values = {str(k): float(k) for k in range(keys)}
    g.add_node("test.keys", "src", {"values": values})
    prev = "src"
    for d in range(depth):
        g.add_node("test.double", f"k{d}", {"factor": 1.0, "work": work})
        g.connect(f"{prev}.out", f"k{d}.k")
        prev = f"k{d}"
    return g, values, prev


def keyed_speedup(keys: int = 50, depth: int = 5, repeats: int = 3) -> dict[str, float]:
    # Best of a few runs each: the machine is shared, and the ratio is what matters.
    work = _work_for_1ms()
    scratch, one, recomputed = float("inf"), float("inf"), 0
    for r in range(repeats):
        g, values, last = _keyed_chain(keys, depth, work)
        t0 = time.perf_counter()
        g.evaluate(f"{last}.out")
        scratch = min(scratch, time.perf_counter() - t0)
        values["25"] = 99.0 + r
        g.set_param("src", "values", values)
        t0 = time.perf_counter()
        g.evaluate(f"{last}.out")
        one = min(one, time.perf_counter() - t0)
        recomputed = sum(g.stats[f"k{d}"]["keys"] for d in range(depth)) - keys * depth
    return {"keyed_scratch_s": scratch, "keyed_one_key_s": one, "keyed_speedup": scratch / one,
            "keyed_keys_recomputed": recomputed}


def cutoff_saved_evals(depth: int = 20) -> int:
    g = Graph(engine_nodes.registry())
    g.add_node("test.const", "src", {"value": 50.0})
    g.add_node("test.clamp", "clamp", {"limit": 10.0})
    g.connect("src.out", "clamp.x")
    prev = "clamp"
    for i in range(depth):
        g.add_node("test.add", f"d{i}", {"offset": 1.0})
        g.connect(f"{prev}.out", f"d{i}.a")
        prev = f"d{i}"
    g.evaluate()
    g.reset_stats()
    g.set_param("src", "value", 70.0)  # clamp output unchanged
    g.evaluate()
    return sum(s["cutoffs"] for s in g.stats.values())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    res: dict[str, float] = {"overhead_us_per_node": overhead_us_per_node()}
    res.update(edit_last_vs_first())
    res.update(keyed_speedup())
    res["cutoff_saved_evals"] = cutoff_saved_evals()
    targets = {"overhead_us_per_node": "< 20", "keyed_speedup": ">= 20"}
    for k, v in res.items():
        print(f"{k:28s} {v:12.4f}  {('target ' + targets[k]) if k in targets else ''}")
    if args.json:
        print(json.dumps({k: round(v, 6) for k, v in res.items()}))


if __name__ == "__main__":
    main()
