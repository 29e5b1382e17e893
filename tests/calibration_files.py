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
