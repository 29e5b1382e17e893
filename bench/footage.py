"""Footage benchmark: frame fetch at 1280x720 (cached / sequential / random seek), LK tracking
time per endpoint per frame, calibration time for the sample board clip. `--json`: last line."""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _make_video(path: Path, n: int = 60) -> None:
    import cv2

    rng = np.random.default_rng(0)
    base = cv2.resize(rng.integers(0, 255, (90, 160, 3), np.uint8), (1280, 720))
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 24, (1280, 720))
    for i in range(n):
        out.write(np.roll(base, 4 * i, axis=1))
    out.release()


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    from nodes.anim.trace import read_trace
    from nodes.rotoscope.calibrate import BoardPlacement, BoardSpec, calibrate_camera, detect_board
    from nodes.rotoscope.inbetween import track_key
    from nodes.rotoscope.video_source import open_source

    res = {}
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "hd.mp4"
        _make_video(p)
        src = open_source(str(p), cache_frames=128)
        t = time.perf_counter()
        for i in range(60):
            src.frame(i)
        res["fetch_sequential_ms"] = (time.perf_counter() - t) / 60 * 1000
        t = time.perf_counter()
        for _ in range(10):
            for i in range(60):
                src.frame(i)
        res["fetch_cached_us"] = (time.perf_counter() - t) / 600 * 1e6
        cold = open_source(str(p), cache_frames=1)
        order = np.random.default_rng(1).permutation(60)[:20]
        t = time.perf_counter()
        for i in order:
            cold.frame(int(i))
        res["fetch_random_seek_ms"] = (time.perf_counter() - t) / len(order) * 1000
    data = ROOT / "graphs" / "data"
    trace = read_trace(data / "walk.trace.json")
    front = open_source(str(data / "walk_front.mp4"))
    key = trace.keyframes[20]
    for f in range(20, 26):
        front.frame(f)  # decode outside the timing
    t = time.perf_counter()
    r = track_key(key, {"front": front.frame}, 5)
    dt = time.perf_counter() - t
    n_end = 2 * len(key.segments["front"])
    res["track_us_per_endpoint_frame"] = dt / (n_end * len(r.keys)) * 1e6
    t = time.perf_counter()
    calib = open_source(str(data / "calib_front.mp4"))
    spec = BoardSpec()
    dets = [detect_board(calib.frame(i), spec, i) for i in range(calib.n_frames)]
    cal = calibrate_camera("front", dets, calib.size, spec, BoardPlacement(), calib.n_frames - 1,
                           "none")
    res["calibration_s"] = time.perf_counter() - t
    res["calibration_rms_px"] = cal.rms_px
    for k, v in res.items():
        print(f"{k:32s} {v:10.3f}")
    if args.json:
        print(json.dumps(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
