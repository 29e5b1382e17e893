"""The real demo's footage cut as a user's shoot would be, for the sync and naming tests."""

from __future__ import annotations

import subprocess
from pathlib import Path

DEMO = Path(__file__).resolve().parents[1] / "graphs" / "data" / "real"


def demo_with_a_late_view(folder: Path, view: str, frames: int) -> Path:
    """`folder` holding the four demo videos, `view` re-cut with ffmpeg to start `frames`
    frames late (a phone started after the others); the rest are links to the demo's."""
    folder.mkdir(parents=True, exist_ok=True)
    for n in ("cam01", "cam02", "cam03", "cam04"):
        if n != view:
            (folder / f"{n}.mp4").symlink_to(DEMO / f"{n}.mp4")
    subprocess.run(["ffmpeg", "-v", "error", "-i", str(DEMO / f"{view}.mp4"), "-vf",
                    f"trim=start_frame={frames},setpts=PTS-STARTPTS", "-c:v", "libx264",
                    "-preset", "ultrafast", str(folder / f"{view}.mp4")], check=True)
    return folder
