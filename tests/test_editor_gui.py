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


def _run(display: str, tmp: Path, *args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    env = dict(os.environ, DISPLAY=display, XDG_CONFIG_HOME=str(tmp / "config"),
               PYTHONPATH=os.pathsep.join([str(ROOT / "tests"), str(ROOT)]))
    r = subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=timeout,
                       env=env, cwd=ROOT)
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


@pytest.mark.gui
@pytest.mark.parametrize("template", TEMPLATES, ids=[t.name for t in TEMPLATES])
def test_template_smoke(xvfb, tmp_path, template):
    r = _run(xvfb, tmp_path, str(GUI / "smoke.py"), str(template), str(tmp_path / "shot.png"),
             timeout=300)
    assert "smoke ok" in r.stdout
