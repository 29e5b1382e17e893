"""Toy node types for the editor tests: every viewer port type, duck-typed values.

They stand in for the node library (which the editor must never import) so the editor
tests do not depend on it: values expose the attributes the shared types expose."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from nodegraph import LOCAL, Input, NodeError, NodeType, Output, Param, Registry

VIEWS = {"front": (320, 240), "side": (320, 240)}


@dataclass(frozen=True)
class Skel:
    names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    links: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.names)

    def content_key(self) -> bytes:
        return repr(self.names).encode()


def skel() -> Skel:
    names = ["hips", "spine", "head", "l_leg", "l_foot", "r_leg", "r_foot"]
    parents = np.array([-1, 0, 1, 0, 3, 0, 5])
    offsets = np.array([[0, 0, 0], [0, 0.3, 0], [0, 0.4, 0], [0.1, 0, 0], [0, -0.45, 0],
                        [-0.1, 0, 0], [0, -0.45, 0]], float)
    return Skel(names, parents, offsets, names[1:])


@dataclass(frozen=True, eq=False)
class PoseV:
    skeleton: Skel
    frame: int
    root: np.ndarray
    quats: np.ndarray

    def content_key(self) -> bytes:
        return self.root.tobytes() + self.quats.tobytes()


class VideoV:
    def __init__(self, n: int, size: tuple[int, int], tint: int):
        self.n_frames, self.size, self.fps, self.tint = n, size, 24.0, tint

    def __len__(self) -> int:
        return self.n_frames

    def frame(self, n: int) -> np.ndarray:
        w, h = self.size
        img = np.zeros((h, w, 3), np.uint8)
        img[:, :, self.tint] = 90
        img[:, : int(w * (n + 1) / self.n_frames), 1] = 60  # a bar that grows with n
        return img

    def content_key(self) -> bytes:
        return repr((self.n_frames, self.size, self.tint)).encode()


@dataclass(frozen=True, eq=False)
class TimingV:
    slopes_: tuple[float, ...]
    n_frames: int = 48
    fps: float = 24.0

    @property
    def slopes(self) -> tuple[float, ...]:
        return self.slopes_

    @property
    def times(self) -> np.ndarray:
        return np.arange(self.n_frames) / self.fps

    @property
    def knot_times(self) -> np.ndarray:
        return np.linspace(0, (self.n_frames - 1) / self.fps, len(self.slopes_) + 1)

    @property
    def labels(self) -> tuple[int, ...]:
        return tuple(range(0, 12 * (len(self.slopes_) + 1), 12))

    def evaluate(self, t):
        t = np.asarray(t, float)
        kt = self.knot_times
        ku = np.concatenate([[0.0], np.cumsum(np.diff(kt) * np.array(self.slopes_))])
        return np.interp(t, kt, ku)

    def content_key(self) -> bytes:
        return repr(self.slopes_).encode()


@dataclass(frozen=True, eq=False)
class PathV:
    points: np.ndarray

    def evaluate(self, u):
        u = np.asarray(u, float)
        s = np.linspace(0, 1, len(self.points))
        return np.stack([np.interp(u, s, self.points[:, 0]),
                         np.interp(u, s, self.points[:, 1])], axis=-1)

    def content_key(self) -> bytes:
        return self.points.tobytes()


def _value(ctx, inputs, params):
    return {"x": params["value"]}


def _add(ctx, inputs, params):
    if params["offset"] < 0:
        raise NodeError("offset must not be negative")
    return {"x": (inputs["a"] or 0.0) + (inputs["b"] or 0.0) + params["offset"]}


def _video(ctx, inputs, params):
    return {"video": VideoV(params["frames"], VIEWS["front"], 2 if params["tint"] == "blue" else 0)}


def _trace(ctx, inputs, params):
    """The pack's own trace value (the viewers edit it with the pack's typed edits)."""
    from nodes.anim.trace import trace_from_dict
    from nodes.rotoscope.stick_trace import trace_to_keyed

    return {"trace": trace_to_keyed(trace_from_dict(params["trace"] or sample_trace(())))}


def _figure_key(ctx, key, inputs, params):
    sk = skel()
    q = np.tile([0.0, 0.0, 0.0, 1.0], (len(sk.names), 1))
    q[3] = Rotation.from_euler("x", 20 * np.sin(key / 4), degrees=True).as_quat()
    q[5] = Rotation.from_euler("x", -20 * np.sin(key / 4), degrees=True).as_quat()
    over = (params["overrides"] or {}).get(str(key), {})
    for link, euler in over.items():
        if link in sk.names:
            i = sk.names.index(link)
            q[i] = (Rotation.from_euler("ZXY", euler, degrees=True)
                    * Rotation.from_quat(q[i])).as_quat()
    return {"poses": PoseV(sk, key, np.array([0.05 * key, 0.9, 0.0]), q)}


def _timing(ctx, inputs, params):
    slopes = params["slopes"] or [1.0, 1.0, 1.0]
    return {"timing": TimingV(tuple(float(s) for s in slopes))}


def _path(ctx, inputs, params):
    return {"path": PathV(np.array(params["points"], float).reshape(-1, 2))}


def _sink(ctx, inputs, params):
    return {"files": []}


NODE_TYPES = [
    NodeType("test.value", "rotoscope", "A number.", outputs=(Output("x", "float"),),
             params=(Param("value", "float", 1.0, min=0.0, max=10.0, doc="the number"),
                     Param("mode", "choice", "a", choices=("a", "b")),
                     Param("on", "bool", True), Param("file", "path", "", widget="file"),
                     Param("where", "vec3", [0.0, 0.0, 0.0]),
                     Param("tint", "color", [1.0, 0.5, 0.0, 1.0])),
             compute=_value),
    NodeType("test.add", "editing", "Add two numbers.",
             inputs=(Input("a", "float", optional=True), Input("b", "float", optional=True)),
             outputs=(Output("x", "float"),), params=(Param("offset", "float", 0.0),),
             compute=_add),
    NodeType("test.video", "rotoscope", "Synthetic footage.", outputs=(Output("video", "video"),),
             params=(Param("frames", "int", 24, min=1, max=500),
                     Param("tint", "choice", "red", choices=("red", "blue"))),
             compute=_video),
    NodeType("test.stick_trace", "rotoscope", "Inline stick trace.",
             inputs=(Input("front", "video", optional=True), Input("side", "video", optional=True)),
             outputs=(Output("trace", "trace"),),
             params=(Param("trace", "json", {}, widget="trace"),), compute=_trace),
    NodeType("test.figure", "rotoscope", "Keyed poses.",
             inputs=(Input("trace", "trace", keyed=True),),
             outputs=(Output("poses", "poseset"),),
             params=(Param("overrides", "json", {}, widget="multiline"),),
             keying=LOCAL, compute_key=_figure_key),
    NodeType("test.timing", "editing", "A timing curve.", outputs=(Output("timing", "timing"),),
             params=(Param("slopes", "json", [1.0, 1.0, 1.0]),), compute=_timing),
    NodeType("test.path", "editing", "A ground path.", outputs=(Output("path", "path"),),
             params=(Param("points", "json", [[0, 0], [0, 2], [1, 4]]),), compute=_path),
    NodeType("test.sink", "output", "Writes nothing.", inputs=(Input("x", "any"),),
             outputs=(Output("files", "files"),), compute=_sink),
]


def registry() -> Registry:
    reg = Registry()
    from nodes import CATEGORIES

    for cat, colour in CATEGORIES:  # the packs' pipeline order and title colours
        reg.add_category(cat, colour)
    for name in ("trace", "video", "poseset", "timing", "path", "footprints", "clip"):
        reg.add_port_type(name)
    for nt in NODE_TYPES:
        reg.add(nt)
    return reg


def sample_trace(frames=(0, 12, 24)) -> dict:
    keys = []
    for f in frames:
        x = 100 + 2 * f
        keys.append({"frame": f, "segments": {
            "front": {"spine": [[x, 120], [x, 80]], "head": [[x, 80], [x, 50]]},
            "side": {"spine": [[160, 120], [165, 80]]}}, "twist": {}, "root": {}})
    return {"format": "rotograph.trace", "version": 1, "skeleton": "toy",
            "views": {v: {"source": "", "size": list(s)} for v, s in VIEWS.items()},
            "keyframes": keys}


def sample_graph(reg: Registry | None = None):
    """Every viewer's node, linked: the session the GUI tests drive."""
    from nodegraph import Graph

    g = Graph(reg or registry())
    g.add_node("test.video", "front_video", pos=(20, 20))
    g.add_node("test.video", "side_video", params={"tint": "blue"}, pos=(20, 160))
    g.add_node("test.stick_trace", "trace", params={"trace": sample_trace()}, pos=(240, 60))
    g.add_node("test.figure", "solve", pos=(460, 60))
    g.add_node("test.timing", "timing", pos=(460, 220))
    g.add_node("test.path", "path", pos=(460, 340))
    g.connect("front_video.video", "trace.front")
    g.connect("side_video.video", "trace.side")
    g.connect("trace.trace", "solve.trace")
    return g
