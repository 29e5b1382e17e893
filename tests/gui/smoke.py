"""Open a graph file through `rotograph edit --screenshot` and check the picture.

usage: python smoke.py GRAPH OUT.png"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np


def main() -> int:
    graph, out = Path(sys.argv[1]), Path(sys.argv[2])
    r = subprocess.run([sys.executable, "-m", "nodegraph.cli", "edit", str(graph),
                        "--screenshot", str(out), "--frames", "3", "--size", "1280x780"],
                       capture_output=True, text=True, timeout=120)
    if r.returncode != 0:
        print(r.stdout, r.stderr, file=sys.stderr)
        return r.returncode
    img = cv2.imread(str(out))
    if img is None or img.shape[:2] != (780, 1280):
        print(f"bad screenshot {None if img is None else img.shape}", file=sys.stderr)
        return 1
    if float(np.std(img)) < 5:  # a blank frame means nothing was drawn
        print("screenshot is blank", file=sys.stderr)
        return 1
    print(f"smoke ok {graph.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
