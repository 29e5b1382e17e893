"""Teach the batch result store (nodegraph.batch.value_codec) the node library's values.

Registered from `nodes.register`, so every process that loads the pack (a Dask worker,
the CLI) can write and read them; the engine itself never imports this package.
Dataclasses are stored field by field and rebuilt through their constructor (their
`__post_init__` re-derives caches such as a timing curve's spline). Footage (a video
source with its open decoder, a synchronised view of one, the named views) is stored as a
reference, never as a live decoder or its frames: the path, the params it was opened with
and the files' identity; reading the entry opens the footage again and refuses (a miss)
when the files changed or went (`video_source.reopen_footage`). Footage read otherwise than
it says (cut, retimed, pictures missing) is not stored, so its node warns in every run.
Tags are fixed names (not import paths) so a refactor that moves a class keeps old stores."""

from __future__ import annotations

import importlib
from typing import Any

import numpy as np

_DONE = False


# (module under nodes/, class, tag): dataclasses stored field by field.
DATACLASSES: tuple[tuple[str, str, str], ...] = (
    ("anim.skeleton", "Joint", "rotograph.Joint"),
    ("anim.skeleton", "Skeleton", "rotograph.Skeleton"),
    ("anim.motion", "Pose", "rotograph.Pose"),
    ("anim.motion", "Clip", "rotograph.Clip"),
    ("anim.trace", "ViewInfo", "rotograph.ViewInfo"),
    ("anim.trace", "TraceKey", "rotograph.TraceKey"),
    ("anim.trace", "Trace", "rotograph.Trace"),
    ("anim.camera", "Camera", "rotograph.Camera"),
    ("anim.rig", "CameraRig", "rotograph.CameraRig"),
    ("anim.segments", "Segments3D", "rotograph.Segments3D"),
    ("rotoscope.sync", "Sync", "rotograph.Sync"),
    ("anim.velocity", "Velocity", "rotograph.Velocity"),
    ("anim.timing", "TimingControls", "rotograph.TimingControls"),
    ("anim.timing", "TimingCurve", "rotograph.TimingCurve"),
    ("anim.path", "Path", "rotograph.Path"),
    ("anim.footprints", "Footprint", "rotograph.Footprint"),
    ("anim.footprints", "Penetration", "rotograph.Penetration"),
    ("anim.footprints", "Footprints", "rotograph.Footprints"),
)


def _class(module: str, name: str) -> type | None:
    """The class, or None when its module does not import (nodes.register reports that)."""
    try:
        return getattr(importlib.import_module(f"nodes.{module}"), name)
    except Exception:
        return None


def _poseset_codec() -> tuple[type, Any, Any]:
    from .anim.motion import PoseSet  # anim is the shared types package: always importable

    def enc(ps: PoseSet) -> dict[str, Any]:
        return {"poses": {int(k): ps[k] for k in ps}, "skeleton": ps.skeleton}

    def dec(d: dict[str, Any]) -> PoseSet:
        return PoseSet(d["poses"], d["skeleton"])

    return PoseSet, enc, dec


def _rotation_codec() -> tuple[type, Any, Any]:
    from scipy.spatial.transform import Rotation

    from nodegraph.batch import Uncodable

    def enc(r: Rotation) -> dict[str, Any]:
        q = r.as_quat()
        # from_quat renormalises: store only what comes back bit for bit.
        if not np.array_equal(Rotation.from_quat(q).as_quat(), q):
            raise Uncodable("rotation does not survive from_quat exactly")
        return {"quat": q}

    return Rotation, enc, lambda d: Rotation.from_quat(d["quat"])


def _footage_codecs() -> list[tuple[tuple[type, Any, Any], str]]:
    """Footage as references (empty when the rotoscope stage does not import)."""
    try:
        from .rotoscope import sync
        from .rotoscope import video_source as vs
    except Exception:
        return []

    def views(d: dict[str, Any]) -> Any:
        return sync.Views(d["views"])

    sources = [((cls, vs.footage_reference, vs.reopen_footage), f"rotograph.footage.{cls.kind}")
               for cls in (vs.VideoFileSource, vs.ImageSequenceSource, vs.StillImageSource)]
    return [*sources,
            ((sync.SyncedVideo, sync.SyncedVideo.reference,
              lambda d: sync.SyncedVideo(d["source"], d["offset"])), "rotograph.SyncedVideo"),
            ((sync.Views, sync.Views.reference, views), "rotograph.Views")]


def install() -> None:
    """Register the codecs once per process (idempotent: every registry load calls it)."""
    global _DONE
    if _DONE:
        return
    from nodegraph.batch import register_codec, register_dataclass

    for module, name, tag in DATACLASSES:
        cls = _class(module, name)
        if cls is not None:
            register_dataclass(cls, tag=tag)
    for (cls, enc, dec), tag in ((_poseset_codec(), "rotograph.PoseSet"),
                                 (_rotation_codec(), "scipy.Rotation"), *_footage_codecs()):
        register_codec(cls, enc, dec, tag=tag)
    _DONE = True
