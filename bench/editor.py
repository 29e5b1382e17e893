"""Editor benchmark under X (starts its own Xvfb when there is no display).

Figures: `fps` while scrubbing the trace viewer through the footage (3D view open),
`edit_latency_ms_median` (and `_max`) over 20 releases of a timing slope handle, from the
release to the curves and 3D viewers showing the re-evaluated graph, with the output nodes
idle as while editing (`output_node_runs_during_edits` says they stayed idle), and
`fps_empty_viewport`, an empty viewport of the same size measured right after (the GL
stack's ceiling on this machine at this moment), and `cpu_ms_per_frame` (process CPU
time per frame, all threads) for both: the load-free figures on a shared machine.
`edit_eval_ms_median` is the engine's share of the latency (the evaluation alone).
Uses graphs/two_view*.graph.json when a template exists, else the toy two-view graph of
the editor tests.

With `--scale`, the editor on big graphs instead (bench/editor_scale.py, one process a
graph): chains and wide fans (bench/editor_graphs.py) of `--sizes` nodes, each figure a
dict shape -> node count -> value: `editor_open_s` (file opened to the first frame on
screen), `editor_ready_s` (to every node of the view drawn), `editor_frame_ms` and
`editor_frame_cpu_ms` (idle, the graph framed as it opens: zoom 0.25 on a big graph),
`editor_work_frame_ms` (at zoom 1), `editor_pan_frame_ms` / `_max_ms` (a real middle-drag
at zoom 1), `editor_drawn` (nodes drawn when framed), `editor_eval_s` (opening to the
whole graph evaluated in the editor's worker), `editor_jump_s` (Frame selected on
the far end's node until it is drawn), `editor_edit_param_ms`, `editor_edit_move_ms`,
`editor_edit_link_ms` (an edit of a drawn node to the frame after its evaluation) and
`editor_edit_frame_max_ms` (the longest frame over those edits), `editor_save_s` and
`editor_saved_same` (saved through the editor and read back as the same document), with
the machine's load.

    python bench/editor.py [--json] [--graph G] [--seconds S]
    python bench/editor.py --scale [--sizes 100,500,2000,5000,20000] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def _with_display(argv: list[str]) -> int | None:
    """Re-run this script under a private Xvfb when no display is reachable."""
    from nodegraph.editor.display import display_problem

    if display_problem() is None:
        return None
    if shutil.which("Xvfb") is None:
        print("error: no display and no Xvfb", file=sys.stderr)
        return 3
    n = next(i for i in range(200, 300) if not Path(f"/tmp/.X{i}-lock").exists())
    xvfb = subprocess.Popen(["Xvfb", f":{n}", "-screen", "0", "1600x900x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(100):
            if Path(f"/tmp/.X11-unix/X{n}").exists():
                break
            time.sleep(0.05)
        env = dict(os.environ, DISPLAY=f":{n}")
        return subprocess.run([sys.executable, __file__, *argv], env=env).returncode
    finally:
        xvfb.terminate()
        xvfb.wait(timeout=10)


BASELINE = """
import time, dearpygui.dearpygui as dpg
dpg.create_context(); dpg.create_viewport(width=1600, height=900, x_pos=0, y_pos=0)
with dpg.window(tag="w"):
    dpg.add_text("empty")
dpg.set_primary_window("w", True); dpg.setup_dearpygui(); dpg.show_viewport()
for _ in range(5):
    dpg.render_dearpygui_frame()
t, c, n = time.perf_counter(), time.process_time(), 0
while time.perf_counter() - t < 2:
    dpg.render_dearpygui_frame(); n += 1
print(n / 2, 1000 * (time.process_time() - c) / n); dpg.destroy_context()
"""


def baseline_fps() -> tuple[float, float]:
    """An empty 1600x900 viewport on this machine now: what the GL stack alone allows
    (the machine is shared, so the editor's fps is read against this)."""
    r = subprocess.run([sys.executable, "-c", BASELINE], capture_output=True, text=True,
                       timeout=60)
    try:
        fps, cpu = r.stdout.strip().splitlines()[-1].split()
        return round(float(fps), 1), round(float(cpu), 1)
    except (ValueError, IndexError):
        return float("nan"), float("nan")


def _graph(path: str | None):
    from nodegraph import Graph

    candidates = [Path(path)] if path else sorted((ROOT / "graphs").glob("two_view*.graph.json"))
    if candidates:
        return Graph.load(candidates[0]), candidates[0].name
    import editor_nodes

    return editor_nodes.sample_graph(), "toy two-view graph (tests/editor_nodes.py)"


def _pick(g, port_types: tuple[str, ...]) -> str | None:
    for nid in g.topological():
        nt = g.nodes[nid].type
        if nt is not None and any(o.type in port_types for o in nt.outputs):
            return nid
    return None


EDITS = 20


def _shows_new(ed, nid: str, before: tuple) -> bool:
    """Both viewers redrawn with the node's re-evaluated value (not a stale one)."""
    s = ed.state
    curves, view3d = ed.panels["curves"], ed.panels["3d"]
    if curves.dragged or s.pending or s.graph.status(nid) != "cached":
        return False
    if curves._shown == before[0] or view3d._drawn == before[1]:
        return False
    out = next(o.name for o in s.graph.nodes[nid].type.outputs if o.type == "timing")
    return curves._shown[0].obj is s.graph.value(f"{nid}.{out}")


SCALE_FIGURES = ("open_s", "ready_s", "frame_ms", "frame_cpu_ms", "work_frame_ms",
                 "work_frame_cpu_ms", "pan_frame_ms", "pan_frame_max_ms", "drawn", "work_drawn",
                 "jump_s", "jump_shows_node", "eval_s", "edit_param_ms", "edit_move_ms",
                 "edit_link_ms", "edit_frame_max_ms", "edit_frame_median_ms",
                 "edit_frames", "save_s", "saved_same", "timed_out_s")


def scale_figures(sizes: list[int], shapes: list[str], timeout: float) -> dict[str, object]:
    """Each (shape, size) opened in its own process (one viewport a process)."""
    import tempfile

    out: dict[str, object] = {"load_before": list(os.getloadavg())}
    figs: dict[str, dict[str, dict[str, object]]] = {f"editor_{k}": {} for k in SCALE_FIGURES}
    with tempfile.TemporaryDirectory() as tmp:
        for shape in shapes:
            for n in sizes:
                cmd = [sys.executable, str(ROOT / "bench" / "editor_scale.py"), shape, str(n),
                       tmp]
                try:
                    text = subprocess.run(cmd, capture_output=True, text=True,
                                          timeout=timeout).stdout
                    late = False
                except subprocess.TimeoutExpired as exc:  # the stages it reached
                    text, late = exc.stdout or "", True
                    text = text.decode() if isinstance(text, bytes) else text
                lines = text.strip().splitlines()
                got = json.loads(lines[-1]) if lines else {}
                if late:
                    got["timed_out_s"] = timeout
                print(f"{shape} {n}: {got}", file=sys.stderr)
                for k in SCALE_FIGURES:
                    figs[f"editor_{k}"].setdefault(shape, {})[str(n)] = got.get(k)
    out.update(figs)
    out["load_after"] = list(os.getloadavg())
    out["fps_empty_viewport"], out["cpu_ms_per_frame_empty"] = baseline_fps()
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--graph")
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--scale", action="store_true", help="the editor on big graphs")
    ap.add_argument("--sizes", default="100,500,2000,5000,20000")
    ap.add_argument("--shapes", default="chain,wide")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds a graph (--scale)")
    args = ap.parse_args()
    rc = _with_display(sys.argv[1:])
    if rc is not None:
        return rc
    if args.scale:
        res = scale_figures([int(x) for x in args.sizes.split(",")], args.shapes.split(","),
                            args.timeout)
        for k, v in res.items():
            print(f"{k}: {v}")
        if args.json:
            print(json.dumps(res))
        return 0
    from nodegraph.editor import app
    from nodegraph.editor.state import EditorState

    g, name = _graph(args.graph)
    state = EditorState(g)
    results: dict[str, float | str] = {"graph": name}

    def script(ed):
        s = ed.state
        ed.settle(5, timeout=600)
        s.viewer_nodes["trace"] = _pick(g, ("trace",)) or ""
        s.viewer_nodes["3d"] = _pick(g, ("poseset", "clip")) or ""
        ed.show("trace")
        ed.show("3d")
        ed.settle(5)
        # scrubbing the trace viewer (footage + strokes) with the 3D view open
        count = max(2, ed.panels['trace']._frame_count())
        n, t0, c0 = 0, time.perf_counter(), time.process_time()
        while time.perf_counter() - t0 < args.seconds:
            s.frame = (s.frame + 1) % count
            n += 1
            yield
        results["fps"] = round(n / (time.perf_counter() - t0), 1)
        # CPU time per frame (all threads, llvmpipe's too): the figure that does not
        # depend on what else the shared machine is running
        results["cpu_ms_per_frame"] = round(1000 * (time.process_time() - c0) / n, 1)
        # edit latency: a slope handle released -> the curves and 3D viewers redrawn
        timing = next((n for n, x in g.nodes.items()
                       if x.type is not None and x.type.param("slopes") is not None), None)
        if timing is None:
            return
        s.viewer_nodes["curves"] = timing
        s.viewer_nodes["3d"] = timing  # its re-timed clip output
        ed.show("curves")
        ed.settle(5)
        curves, view3d = ed.panels["curves"], ed.panels["3d"]
        t0 = time.perf_counter()
        while not curves.handle_items() and time.perf_counter() - t0 < 60:
            yield  # the timing curve drawn with its handles
        print(f"timing node {timing}: {len(curves.handle_items())} slope handles",
              file=sys.stderr)
        writers = s.writers()
        runs = {n: g.stats.get(n, {}).get("evals", 0) for n in writers}
        lat: list[float] = []
        evals: list[float] = []
        for k in range(EDITS):
            before = (curves._shown, view3d._drawn)
            t0 = time.perf_counter()
            # a handle released: the value the drag left, written by the release path
            curves.dragged = {0: 1.0 + 0.05 * (k % 10 + 1)}
            while not _shows_new(ed, timing, before):
                if time.perf_counter() - t0 > 60:
                    print(f"edit {k} never reached the viewers: busy={s.worker.busy} "
                          f"pending={len(s.pending)} wanted={s.eval_wanted} "
                          f"curves={curves._shown == before[0]} "
                          f"3d={view3d._drawn == before[1]} status={s.status.text}",
                          file=sys.stderr)
                    return
                yield
            lat.append(time.perf_counter() - t0)  # the frame that drew it has rendered
            r = s.first_result
            evals.append(r.seconds if r is not None else float("nan"))
            while s.worker.busy or s.eval_wanted:  # the rest of the graph catches up
                yield
        lat.sort()
        evals.sort()
        results["edit_eval_ms_median"] = round(1000 * evals[len(evals) // 2], 1)
        results["edit_latency_ms_median"] = round(1000 * lat[len(lat) // 2], 1)
        results["edit_latency_ms_max"] = round(1000 * lat[-1], 1)
        results["edits"] = len(lat)
        results["output_node_runs_during_edits"] = sum(
            g.stats.get(n, {}).get("evals", 0) - runs[n] for n in writers)

    app.run(state, size=(1600, 900), script=script)
    results["fps_empty_viewport"], results["cpu_ms_per_frame_empty"] = baseline_fps()
    for k, v in results.items():
        print(f"{k}: {v}")
    if args.json:
        print(json.dumps(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
