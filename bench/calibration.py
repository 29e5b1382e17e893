"""Calibration benchmark on the Pose2Sim demo: Qualisys vs Pose2Sim TOML import agreement,
plain chessboard intrinsics from the demo's photos against Qualisys (focal, principal point,
k1, RMS), and camera centres from clicked scene points (simulated clicks, 0.5 px noise:
the demo ships none). `--json`: the last line is one JSON object."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
PHOTOS = ROOT.parent / "shared" / "data" / "real" / "pose2sim_single" / "calibration" \
    / "intrinsics"
SCENE = np.array([[-2.0, 0.3, 0.0], [-2.0, 0.0, 0.0], [-2.0, 0.0, 0.05], [-2.0, -0.3, 0.0],
                  [0.0, 0.3, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.05], [0.0, -0.3, 0.0]])


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    from nodes.rotoscope.chessboard import (
        Chessboard,
        calibrate_intrinsics,
        camera_sources,
        pose_from_points,
        read_views,
    )
    from nodes.rotoscope.rig_import import Z_UP_TO_Y_UP, read_rig

    data = ROOT / "graphs" / "data" / "real"
    q, t = read_rig(data / "Calib.qca.txt"), read_rig(data / "Calib_pose2sim.toml")
    res: dict = {
        "import_K_max_diff_px": float(max(np.abs(a.K - b.K).max()
                                          for a, b in zip(q.cameras, t.cameras, strict=True))),
        "import_center_max_diff_mm": float(max(1000 * np.linalg.norm(a.center - b.center)
                                               for a, b in zip(q.cameras, t.cameras,
                                                               strict=True))),
        "chessboard": {}}
    board = Chessboard(4, 7, 0.06)
    start = time.perf_counter()
    n_photos = 0
    for name, src in camera_sources(PHOTOS, r"(cam\d+)").items():
        views = read_views(src, board)
        n_photos += len(views)
        intr = calibrate_intrinsics(name, views, board)
        ref = q.camera(name)
        clicks = ref.project(SCENE @ Z_UP_TO_Y_UP.T)
        clicks += np.random.default_rng(0).normal(0, 0.5, clicks.shape)
        pose = pose_from_points(intr, clicks, SCENE @ Z_UP_TO_Y_UP.T)
        res["chessboard"][name] = {
            "f_px": round(float(intr.K[0, 0]), 1), "f_qualisys_px": round(float(ref.K[0, 0]), 1),
            "f_diff_pct": round(float(100 * (intr.K[0, 0] / ref.K[0, 0] - 1)), 2),
            "pp_px": [round(float(v), 1) for v in intr.K[:2, 2]],
            "pp_qualisys_px": [round(float(v), 1) for v in ref.K[:2, 2]],
            "pp_diff_px": round(float(np.linalg.norm(intr.K[:2, 2] - ref.K[:2, 2])), 1),
            "k1": round(float(intr.dist[0]), 4), "k1_qualisys": round(float(ref.dist[0]), 4),
            "rms_px": round(intr.rms_px, 3), "photos_used": len(intr.per_view_px),
            "sigma_f_px": round(intr.std.get("fx", float("nan")), 1),
            "sigma_pp_px": [round(intr.std.get("cx", float("nan")), 1),
                            round(intr.std.get("cy", float("nan")), 1)],
            "rms_with_qualisys_px": round(intr.rms_with(ref) or float("nan"), 3),
            "rejected": intr.rejected,
            "scene_pose_rms_px": round(pose.rms_px, 2),
            "center_diff_mm": round(float(1000 * np.linalg.norm(pose.camera.center
                                                                - ref.center)), 1)}
    res["chessboard_s_per_photo"] = round((time.perf_counter() - start) / max(n_photos, 1), 3)
    for name, r in res["chessboard"].items():
        print(f"{name}: f {r['f_px']} vs {r['f_qualisys_px']} ({r['f_diff_pct']:+.2f}%), "
              f"pp {r['pp_px']} vs {r['pp_qualisys_px']} ({r['pp_diff_px']} px), k1 {r['k1']} "
              f"vs {r['k1_qualisys']}, RMS {r['rms_px']} px on {r['photos_used']} photos "
              f"({r['rms_with_qualisys_px']} px through Qualisys' K; sigma f "
              f"{r['sigma_f_px']}, pp {r['sigma_pp_px']} px), "
              f"centre {r['center_diff_mm']} mm off")
    print(f"import: K {res['import_K_max_diff_px']:.3g} px, centres "
          f"{res['import_center_max_diff_mm']:.3g} mm apart; "
          f"{res['chessboard_s_per_photo']} s per photo")
    if args.json:
        print(json.dumps(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
