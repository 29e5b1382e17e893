"""The editor under Xvfb: each scenario runs in its own process (one viewport per process)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
GUI = ROOT / "tests" / "gui"
TEMPLATES = sorted((ROOT / "graphs").glob("*.graph.json"))


def _free_display() -> int:
    for n in range(90, 190):
        if not Path(f"/tmp/.X{n}-lock").exists() and not Path(f"/tmp/.X11-unix/X{n}").exists():
            return n
    raise RuntimeError("no free X display number")


def _missing(why: str) -> None:
    """CI installs the display tools (.ci/run): there a missing one is a failure, not a skip."""
    if os.environ.get("CI"):
        pytest.fail(why)
    pytest.skip(why)


@pytest.fixture(scope="module")
def xvfb():
    if shutil.which("Xvfb") is None:
        _missing("Xvfb is not installed (apt-get install xvfb xauth libgl1-mesa-dri ...)")
    n = _free_display()
    proc = subprocess.Popen(["Xvfb", f":{n}", "-screen", "0", "1280x800x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    sock = Path(f"/tmp/.X11-unix/X{n}")
    for _ in range(100):
        if sock.exists():
            break
        time.sleep(0.05)
    yield f":{n}"
    proc.terminate()
    proc.wait(timeout=10)


def _run(display: str, tmp: Path, *args: str, timeout: float = 120,
         cwd: Path = ROOT) -> subprocess.CompletedProcess:
    env = dict(os.environ, DISPLAY=display, XDG_CONFIG_HOME=str(tmp / "config"),
               XDG_CACHE_HOME=str(tmp / "cache"),
               PYTHONPATH=os.pathsep.join([str(ROOT / "tests"), str(ROOT)]))
    r = subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=timeout,
                       env=env, cwd=cwd)
    assert r.returncode == 0, f"{args[0]} failed ({r.returncode}):\n{r.stdout}\n{r.stderr[-4000:]}"
    return r


def test_no_display_prints_a_clear_message(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    r = subprocess.run([sys.executable, "-m", "nodegraph.cli", "edit"], capture_output=True,
                       text=True, env=env, timeout=60)
    assert r.returncode == 3 and "no display" in r.stderr and "rotograph run" in r.stderr
    env["DISPLAY"] = ":1234"  # nothing listens there
    r = subprocess.run([sys.executable, "-m", "nodegraph.cli", "edit"], capture_output=True,
                       text=True, env=env, timeout=60)
    assert r.returncode == 3 and "cannot open X display ':1234'" in r.stderr


@pytest.mark.gui
def test_scripted_session(xvfb, tmp_path):
    r = _run(xvfb, tmp_path, str(GUI / "session.py"), str(tmp_path))
    assert "session ok" in r.stdout
    assert (tmp_path / "session.png").stat().st_size > 10_000


@pytest.mark.gui
def test_real_gestures(xvfb, tmp_path):
    if shutil.which("xdotool") is None:
        _missing("xdotool is not installed (apt-get install xdotool)")
    r = _run(xvfb, tmp_path, str(GUI / "gestures.py"), str(tmp_path))
    assert "gestures ok" in r.stdout


@pytest.mark.gui
def test_cli_screenshot_of_a_saved_graph(xvfb, tmp_path):
    """A graph file of types this install lacks opens as placeholders and still renders."""
    import editor_nodes

    path = tmp_path / "toy.graph.json"
    editor_nodes.sample_graph().save(path)
    r = _run(xvfb, tmp_path, str(GUI / "smoke.py"), str(path), str(tmp_path / "toy.png"))
    assert "smoke ok" in r.stdout


def _listing(folder: Path) -> dict[str, tuple[int, int]]:
    """Every file under a folder with its size and mtime (what a write would change)."""
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.gui
@pytest.mark.parametrize("template", TEMPLATES, ids=[t.name for t in TEMPLATES])
def test_template_opens_truthfully_and_writes_nothing(xvfb, tmp_path, template, request):
    """The trace viewer shows the footage the trace names, the 3D viewer plays at the
    footage's rate, and opening and closing the template writes no file: not in the
    current folder, not in the graph's folder (outputs idle until Export)."""
    if template.name == "real_capture.graph.json":  # detections from the session's cache
        request.getfixturevalue("detection_cache")  # (ROTOGRAPH_DETECTIONS, inherited)
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    before = (_listing(cwd), _listing(template.parent))
    r = _run(xvfb, tmp_path, str(GUI / "templates.py"), str(template),
             str(tmp_path / "shot.png"), timeout=600, cwd=cwd)
    assert "template ok" in r.stdout
    assert (_listing(cwd), _listing(template.parent)) == before
    assert (tmp_path / "shot.png").stat().st_size > 10_000


@pytest.mark.gui
def test_navigation_gestures(xvfb, tmp_path):
    if shutil.which("xdotool") is None:
        _missing("xdotool is not installed (apt-get install xdotool)")
    r = _run(xvfb, tmp_path, str(GUI / "navigation.py"), str(tmp_path))
    assert "navigation ok" in r.stdout


@pytest.mark.gui
def test_viewers_meet_odd_values_and_failures(xvfb, tmp_path):
    """A 1-frame clip, a 150-joint skeleton, a trace naming views it lacks: no viewer fails;
    a failed node is said by its viewer; an unknown type's node keeps its links drawn."""
    r = _run(xvfb, tmp_path, str(GUI / "odd_values.py"), str(tmp_path))
    assert "odd values ok" in r.stdout


@pytest.mark.gui
def test_a_graph_with_bad_links_and_values_opens_to_be_fixed(xvfb, tmp_path):
    """Bad links dropped and named, a bad value marked and not run on the default; the
    inspector's buttons (clicked with the pointer) remove a typo'd param and put the
    default in place of the refused value; saved, it loads strictly."""
    r = _run(xvfb, tmp_path, str(GUI / "broken_graph.py"), str(tmp_path))
    assert "broken graph ok" in r.stdout
    assert (tmp_path / "broken_graph.png").stat().st_size > 10_000


@pytest.mark.gui
def test_big_graphs_draw_the_view_and_lose_nothing(xvfb, tmp_path):
    """2,000 then 20,000 nodes: only the nodes in view are drawn (consistently: positions,
    links between drawn nodes), a real middle-drag draws the nodes it brings in, and hidden
    nodes evaluate and come through select, copy/paste, select all + delete + undo, frame
    selected, autosave and save unchanged."""
    if shutil.which("xdotool") is None:
        _missing("xdotool is not installed (apt-get install xdotool)")
    r = _run(xvfb, tmp_path, str(GUI / "big_graph.py"), str(tmp_path), timeout=900)
    assert "big graph ok" in r.stdout
    assert (tmp_path / "big_graph.png").stat().st_size > 10_000
