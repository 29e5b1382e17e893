"""A template opened and closed in the editor: the trace viewer shows the footage the trace
names (for every view), the 3D viewer plays at the footage's own rate, and nothing is
written (the test compares folder listings around this process).

usage: python templates.py GRAPH OUT.png"""

from __future__ import annotations

import sys
from pathlib import Path

from common import check, frames

from nodegraph.editor import app
from nodegraph.editor.state import EditorState
from nodes.rotoscope.viewers import footage

GRAPH, OUT = Path(sys.argv[1]), Path(sys.argv[2])


def script(ed):
    s = ed.state
    yield from frames(ed, 3)
    ed.settle(3, timeout=600)
    g = s.graph
    traces = [n for n in g.topological() if g.nodes[n].type_name == "rotoscope.stick_trace"]
    check(len(traces) == 1, f"stick traces: {traces}")
    s.selection = traces
    s.follow_selection()
    ed.show("trace")
    ed.settle(3)
    panel = ed.panels["trace"]
    named = footage.footage_paths(g, traces[0], panel.value)
    check(bool(named) and set(named) == set(panel.views), f"views {panel.views}, named {named}")
    for view, path in named.items():
        shown = panel.videos.get(view)
        check(shown is not None, f"{view}: no footage shown (the trace names {path})")
        files = footage._files(shown)
        check(files == [str(Path(path).resolve())], f"{view}: shows {files}, trace names {path}")
    rate = float(getattr(next(iter(panel.videos.values())), "fps", 0) or 0)
    check(abs(ed.panels["3d"].play_fps() - rate) < 1e-6,
          f"3D plays at {ed.panels['3d'].play_fps()} fps, the footage runs at {rate}")
    check(not ed.errors, f"viewer errors: {ed.errors}")
    print(f"template ok {GRAPH.name}: {named}")


def main() -> int:
    st = EditorState()
    if not st.open(GRAPH):
        print(st.status.text, file=sys.stderr)
        return 1
    return app.run(st, size=(1280, 780), screenshot=OUT, frames=3, script=script)


if __name__ == "__main__":
    sys.exit(main())
