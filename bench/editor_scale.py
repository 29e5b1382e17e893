"""The editor on big graphs: one graph opened in `rotograph edit` in this process (run by
bench/editor.py --scale, one process per graph: one viewport a process).

    python bench/editor_scale.py SHAPE N FOLDER   (under a display; prints one JSON line)

Figures, all wall clock unless said: `open_s` from opening the file (load included) to
the first frame on screen; `ready_s` to the view's nodes all drawn (a big graph builds
them over a few frames); `frame_ms` the median frame idle after the evaluation (the
whole graph framed, as it opens), `frame_cpu_ms` the process's CPU time a frame then (all
threads, llvmpipe's too: the figure a busy machine moves least); `work_frame_ms` at
zoom 1 (the scale a TD edits at); `pan_frame_ms` (median) and `pan_frame_max_ms` while
the canvas is middle-dragged with xdotool (absent without it); `drawn` nodes drawn of
`nodes`; `eval_s` from opening to the first evaluation done (the editor's worker,
all nodes); `save_s` and `saved_same`,
the graph saved through the editor and read back as the same document. Edits, each
the median of 3, from the edit made through the editor's state to the frame after its
evaluation ended (ms): `edit_param_ms` (a param of a drawn node), `edit_move_ms` (the
node moved), `edit_link_ms` (its input unlinked and linked again: two edits), and
`edit_frame_max_ms`, the longest single frame over all of them (the stall a user sees;
an autosave falling due lands in it too), `edit_frame_median_ms` (beside `frame_ms`, the
idle one) and `edit_frames`, the frames an edit took."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "gui"))

import editor_graphs  # noqa: E402
from common import find_empty  # noqa: E402

IDLE_S = 2.0


def _median(xs: list[float]) -> float:
    xs = sorted(xs)
    return xs[len(xs) // 2] if xs else float("nan")


def _xdo(*args: object) -> None:
    subprocess.run(["xdotool", *map(str, args)], check=True)


def main() -> int:
    shape, n, folder = sys.argv[1], int(sys.argv[2]), Path(sys.argv[3])
    from nodegraph.editor import app
    from nodegraph.editor.state import EditorState
    from nodegraph.graph import Graph

    doc = editor_graphs.SHAPES[shape](n)
    path = folder / f"{shape}{n}.graph.json"
    path.write_text(json.dumps(doc))
    Graph()  # the registry loaded (entry points, packs) before the clock starts
    res: dict[str, object] = {"shape": shape, "nodes": n}
    t0 = time.perf_counter()
    state = EditorState(Graph())
    if not state.open(path):
        print(json.dumps({"error": state.status.text}))
        return 1

    marks = Marks(state, t0)
    orig = app.Editor.frame

    def frame(self) -> None:  # the times of the first frame, the view drawn, evaluated
        orig(self)
        marks.after_frame(self)

    def script(ed):
        while not marks.done():
            ed.frame()
        res.update(marks.res)
        say(res)
        measure(ed, state, doc, folder, res)
        return
        yield  # (a script is a generator)

    app.Editor.frame = frame
    app.run(state, size=(1600, 900), script=script)
    print(json.dumps(res))
    return 0


class Marks:
    """Seconds from opening the file to the first frame shown, to every node of the framed
    view drawn (the graph is framed on its first frame; the drawn set is chosen on the
    next), and to the first evaluation done."""

    def __init__(self, state, t0: float):
        self.state, self.t0, self.res = state, t0, {}
        self._framed = 0

    def after_frame(self, ed) -> None:
        now = time.perf_counter() - self.t0
        self.res.setdefault("open_s", now)
        self._framed += ed._framed_graph is self.state.graph
        if "ready_s" not in self.res and self._framed > 1 and \
                not getattr(ed.nodes, "waiting", 0):
            self.res["ready_s"] = now
        s = self.state
        if "eval_s" not in self.res and not (s.worker.busy or s.eval_wanted or s.pending):
            self.res["eval_s"] = now

    def done(self) -> bool:
        return "ready_s" in self.res and "eval_s" in self.res


def say(res: dict) -> None:
    """The figures so far (the bench reads the last line: a graph that times out still
    gives what it reached)."""
    print(json.dumps(res), flush=True)


def frames_until(ed, done, limit_s: float = 600.0) -> None:
    end = time.perf_counter() + limit_s
    while not done() and time.perf_counter() < end:
        ed.frame()


def timed_frames(ed, seconds: float, min_frames: int = 5) -> list[tuple[float, float]]:
    """(wall ms, cpu ms) of each frame while rendering for `seconds`."""
    out: list[tuple[float, float]] = []
    end = time.perf_counter() + seconds
    while time.perf_counter() < end or len(out) < min_frames:
        t, c = time.perf_counter(), time.process_time()
        ed.frame()
        out.append((1000 * (time.perf_counter() - t), 1000 * (time.process_time() - c)))
    return out


def pan(ed) -> dict[str, object]:
    """A real middle-drag of the canvas (xdotool, one step a frame, 450 x 150 px in all),
    from empty canvas (imnodes pans only from there): frame times, and how far the view
    moved."""
    ne = ed.nodes
    found: list = []
    for _ in find_empty(ed, found):
        ed.frame()
    a = found[0]
    _xdo("mousedown", 2)
    ed.frame()
    ed.frame()
    before = ne.grid_origin()
    times = []
    for k in range(1, 31):
        _xdo("mousemove", int(a[0] - 15 * k), int(a[1] - 5 * k))
        t = time.perf_counter()
        ed.frame()
        times.append(1000 * (time.perf_counter() - t))
    _xdo("mouseup", 2)
    ed.frame()
    after = ne.grid_origin()
    frames_until(ed, lambda: not getattr(ne, "waiting", 0))
    moved = None if before is None or after is None else [float(x) for x in after - before]
    return {"pan_px": moved, "pan_frame_ms": _median(times), "pan_frame_max_ms": max(times),
            "pan_drawn": drawn(ne)}


def drawn(ne) -> int:
    return len(getattr(ne, "shown", ne.node_items))


def _edit(ed, state, fn, frames: list[float], limit_s: float = 120.0) -> float:
    """ms from `fn()` (an edit through the state) to the frame after its evaluation; each
    frame's ms into `frames`."""
    t0 = time.perf_counter()
    fn()
    end = t0 + limit_s
    while time.perf_counter() < end:
        t = time.perf_counter()
        ed.frame()
        frames.append(1000 * (time.perf_counter() - t))
        if not (state.worker.busy or state.pending or state.eval_wanted):
            break
    t = time.perf_counter()
    ed.frame()  # the badges of the evaluation just collected
    frames.append(1000 * (time.perf_counter() - t))
    return 1000 * (time.perf_counter() - t0)


def edits(ed, state) -> dict[str, float]:
    """A param change, a move and an unlink + link of one drawn node, three times each: the
    drawn node with an input linked that comes last in the graph's order (the edit's own
    work is then small: what an edit costs beyond it is what grows with the graph)."""
    ne, g = ed.nodes, state.graph
    drawn_ = set(getattr(ne, "shown", ne.node_items))
    nid = next((n for n in reversed(g.topological()) if n in drawn_ and g.inputs_of(n)), None)
    if nid is None:
        return {}
    ((port, src),) = g.inputs_of(nid).items()
    param = next(p for p in g.nodes[nid].type.params if p.type == "float")
    dst = f"{nid}.{port}"
    frames_until(ed, lambda: not (state.worker.busy or state.pending or state.eval_wanted))
    frames: list[float] = []
    times: dict[str, list[float]] = {"param": [], "move": [], "link": []}
    for k in range(3):
        value = float(param.default) + 0.25 * (k + 1)
        times["param"].append(_edit(ed, state, lambda v=value: state.set_param(
            nid, param.name, v), frames))
        to = (g.nodes[nid].pos[0] + 20.0, g.nodes[nid].pos[1])
        times["move"].append(_edit(ed, state, lambda to=to: state.move_node(nid, to), frames))
        times["link"].append(_edit(ed, state, lambda: (state.unlink(dst),
                                                       state.request_link(src, dst)), frames))
    out = {f"edit_{k}_ms": _median(v) for k, v in times.items()}
    out["edit_frame_max_ms"] = max(frames)
    out["edit_frame_median_ms"] = _median(frames)
    out["edit_frames"] = len(frames) / 9.0  # frames an edit took, on average
    return out


def measure(ed, state, doc: dict, folder: Path, res: dict) -> None:
    from nodegraph.document import graph_from_document

    ne = ed.nodes
    for _ in range(3):
        ed.frame()
    idle = timed_frames(ed, IDLE_S)
    res["frame_ms"] = _median([w for w, _ in idle])
    res["frame_cpu_ms"] = _median([c for _, c in idle])
    res["zoom"] = ne.zoom
    res["drawn"] = drawn(ne)
    say(res)
    # the working scale: zoom 1 about the canvas's centre
    c0, c1 = ne.canvas_rect()
    ne.zoom_at((c0 + c1) / 2, 1.0 / ne.zoom)
    frames_until(ed, lambda: not getattr(ne, "waiting", 0))
    work = timed_frames(ed, IDLE_S)
    res["work_frame_ms"] = _median([w for w, _ in work])
    res["work_frame_cpu_ms"] = _median([c for _, c in work])
    res["work_drawn"] = drawn(ne)
    say(res)
    if shutil.which("xdotool"):
        res.update(pan(ed))
    # a jump to the far end of the graph (Frame selected on its last node)
    far = list(state.graph.nodes)[-1]
    tj = time.perf_counter()
    ne.frame([far])
    ed.frame()
    frames_until(ed, lambda: not getattr(ne, "waiting", 0))
    res["jump_s"] = time.perf_counter() - tj
    res["jump_shows_node"] = far in getattr(ne, "shown", ne.node_items)
    out = folder / f"{res['shape']}{res['nodes']}.saved.graph.json"
    ts = time.perf_counter()
    ok = state.save(out)
    res["save_s"] = time.perf_counter() - ts
    saved = json.loads(out.read_text()) if ok else None
    same = graph_from_document(doc, folder).to_document()
    res["saved_same"] = bool(ok and saved["nodes"] == same["nodes"]
                             and saved["links"] == same["links"])
    say(res)
    res.update(edits(ed, state))  # last: they change the graph that was saved above


if __name__ == "__main__":
    sys.exit(main())
