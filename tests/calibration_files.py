"""Calibration files written the way other tools write them, for the readers' tests."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2

from nodes.anim.camera import Camera


def write_easymocap(folder: Path, cams: Sequence[Camera], sizes: bool = True,
                    suffix: str = ".yml", unposed: Sequence[Camera] = ()) -> None:
    """EasyMocap's intri.yml / extri.yml pair (OpenCV FileStorage) for these cameras, in
    their own world (EasyMocap's is Z-up: convert before calling). `sizes=False` leaves
    out H/W, as older EasyMocap files do; `suffix` ".xml" writes FileStorage's XML;
    `unposed` cameras are in intri.yml only (intrinsics calibrated, never posed)."""
    fi = cv2.FileStorage(str(folder / f"intri{suffix}"), cv2.FILE_STORAGE_WRITE)
    fe = cv2.FileStorage(str(folder / f"extri{suffix}"), cv2.FILE_STORAGE_WRITE)
    for fs, listed in ((fi, [*cams, *unposed]), (fe, cams)):
        fs.startWriteStruct("names", cv2.FileNode_SEQ)
        for c in listed:
            fs.write("", c.name)
        fs.endWriteStruct()
    for c in [*cams, *unposed]:
        fi.write(f"K_{c.name}", c.K)
        fi.write(f"dist_{c.name}", c.dist.reshape(1, -1))
        if sizes:
            fi.write(f"H_{c.name}", int(c.size[1]))
            fi.write(f"W_{c.name}", int(c.size[0]))
    for c in cams:
        fe.write(f"R_{c.name}", cv2.Rodrigues(c.R)[0])
        fe.write(f"Rot_{c.name}", c.R)
        fe.write(f"T_{c.name}", c.t.reshape(3, 1))
    fi.release()
    fe.release()


def write_kalibr(path: Path, cams: Sequence[Camera], imu: bool = False) -> None:
    """Kalibr's camchain.yaml for these cameras as kalibr_calibrate_cameras writes it
    (plain YAML, `cam0` … with `T_cn_cnm1` = camera n-1 -> camera n, metres; flow lists as
    PyYAML dumps them); `imu` writes camchain-imucam.yaml's T_cam_imu instead of the
    chain (the IMU at the world's origin). Pinhole cameras are radtan (their first four
    coefficients), fisheye ones equidistant."""
    import numpy as np

    def row(a) -> str:
        return "[" + ", ".join(repr(float(x)) for x in np.ravel(a)) + "]"

    def transform(R, t) -> list[str]:
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, np.ravel(t)
        return [f"  - {row(r)}" for r in T]

    lines = []
    for i, c in enumerate(cams):
        lines.append(f"cam{i}:")
        if imu:
            lines += ["  T_cam_imu:", *transform(c.R, c.t)]
        elif i:
            prev = cams[i - 1]
            R = c.R @ prev.R.T
            lines += ["  T_cn_cnm1:", *transform(R, np.ravel(c.t) - R @ np.ravel(prev.t))]
        fisheye = c.model == "fisheye"
        overlaps = ", ".join(str(j) for j in range(len(cams)) if j != i)
        lines += [f"  cam_overlaps: [{overlaps}]",
                  "  camera_model: pinhole",
                  f"  distortion_coeffs: {row(np.ravel(c.dist)[:4])}",
                  f"  distortion_model: {'equidistant' if fisheye else 'radtan'}",
                  f"  intrinsics: {row([c.K[0, 0], c.K[1, 1], c.K[0, 2], c.K[1, 2]])}",
                  f"  resolution: [{c.size[0]}, {c.size[1]}]",
                  f"  rostopic: /{c.name}/image_raw"]
    path.write_text("\n".join(lines) + "\n")


def write_multical(path: Path, cams: Sequence[Camera], master: int | None = 0,
                   nested_dist: bool = True) -> None:
    """multical's calibration.json (io/export_calib.py, json.dump indent 2): `cameras`
    {name: model, image_size, K, dist (cv2's 1xN row when `nested_dist`)} and
    `camera_poses` in the master camera's frame, keyed `<name>_to_<master>` and the master
    by its name (export_relative); `master=None`: every camera keyed by its name with its
    pose in the cameras' own world (export_camera_poses)."""
    import json

    import numpy as np

    models = {5: "standard", 8: "rational", 12: "thin_prism", 14: "tilted"}
    out: dict = {"cameras": {}, "camera_poses": {}, "image_sets": {"rgb": []}}
    m = cams[master] if master is not None else None
    for c in cams:
        dist = np.ravel(c.dist).tolist()
        out["cameras"][c.name] = {"model": models.get(len(dist), "standard"),
                                  "image_size": list(c.size), "K": np.asarray(c.K).tolist(),
                                  "dist": [dist] if nested_dist else dist}
        R, T = np.asarray(c.R), np.ravel(c.t)
        if m is not None:  # x_c = R x_w + T, x_m = Rm x_w + Tm: x_c = R Rm^T (x_m - Tm) + T
            R, T = R @ m.R.T, T - R @ m.R.T @ np.ravel(m.t)
        key = c.name if m is None or c is m else f"{c.name}_to_{m.name}"
        out["camera_poses"][key] = {"R": R.tolist(), "T": T.tolist()}
    path.write_text(json.dumps(out, indent=2))


def write_jarvis(folder: Path, cams: Sequence[Camera], opencv_layout: bool = False) -> None:
    """JARVIS-MoCap's calibration: one OpenCV FileStorage YAML per camera, <name>.yaml,
    in its primary (first) camera's frame, millimetres, MATLAB's row-vector convention as
    JARVIS-HybridNet's reprojection reads it (`intrinsicMatrix` = K transposed,
    `R` = OpenCV's R transposed, `T`, `distortionCoefficients` 1x5); `opencv_layout`
    writes K and R as OpenCV has them instead."""
    import cv2
    import numpy as np

    R0, t0 = cams[0].R, np.ravel(cams[0].t)
    folder.mkdir(parents=True, exist_ok=True)
    for c in cams:
        R = c.R @ R0.T  # the primary camera's frame is the world
        t = (np.ravel(c.t) - R @ t0) * 1000.0
        fs = cv2.FileStorage(str(folder / f"{c.name}.yaml"), cv2.FILE_STORAGE_WRITE)
        fs.write("intrinsicMatrix", np.asarray(c.K if opencv_layout else c.K.T, float))
        fs.write("distortionCoefficients", np.asarray(c.dist, float).reshape(1, -1)[:, :5])
        fs.write("R", np.asarray(R if opencv_layout else R.T, float))
        fs.write("T", t.reshape(3, 1))
        fs.release()
