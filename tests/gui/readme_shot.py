"""The README picture: the two-view template with the trace, 3D and inspector showing.

usage: python tests/gui/readme_shot.py [OUT.png]   (under X; docs/editor.png by default)"""

from __future__ import annotations

import sys
from pathlib import Path

from common import frames

from nodegraph.editor import app
from nodegraph.editor.state import EditorState

ROOT = Path(__file__).resolve().parents[2]
OUT = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "editor.png"


def script(ed):
    s = ed.state
    yield from frames(ed, 3)
    ed.settle(3, timeout=600)
    ed.frame_all()  # the whole graph in view (a view change)
    yield from frames(ed, 3)
    s.selection = ["solve"]
    keys = sorted(ed.panels['trace'].keys())
    s.frame = keys[len(keys) // 3] if keys else 0
    trace = ed.panels['trace']
    trace.link = "RightForeArm" if "RightForeArm" in trace.links() else trace.link
    ed.panels['3d'].orbit.yaw, ed.panels['3d'].orbit.pitch = 30.0, 12.0
    ed.settle(5)


def main() -> int:
    st = EditorState()
    if not st.open(ROOT / "graphs" / "two_view_capture.graph.json"):
        print(st.status.text, file=sys.stderr)
        return 1
    return app.run(st, size=(1600, 900), screenshot=OUT, frames=5, script=script)


if __name__ == "__main__":
    sys.exit(main())
