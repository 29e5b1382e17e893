"""`rotograph batch --scheduler` on a cluster like a farm's: a `dask scheduler` and two
`dask worker` processes started here (not a LocalCluster), one worker killed mid-batch.

Every process is started in its own session and killed as a group when the test ends,
passed or failed (the workers also give up on their own once the scheduler is gone)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import test_batch_pack as pack

distributed = pytest.importorskip("distributed")

TESTS = str(Path(__file__).parent)
PACK = "test_batch_pack:register"
N_SHOTS, WORK = 8, 12  # 8 shots of about half a second each on a quiet core


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env() -> dict[str, str]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [TESTS, *filter(None, [os.environ.get("PYTHONPATH")])])}
    env.update(OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    return env


def _dask(args: list[str], log: Path) -> subprocess.Popen:
    """A `dask ...` process in its own session (killed with its children as a group)."""
    fh = open(log, "wb")  # noqa: SIM115 (closed when the process is reaped)
    proc = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_" + args[0], *args[1:]],
                            stdout=fh, stderr=subprocess.STDOUT, env=_env(),
                            start_new_session=True)
    proc.log = fh  # type: ignore[attr-defined]
    return proc


def _kill(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    proc.wait(timeout=30)
    proc.log.close()  # type: ignore[attr-defined]


class Farm:
    def __init__(self, root: Path):
        self.root = root
        self.address = f"tcp://127.0.0.1:{_free_port()}"
        self.procs: list[subprocess.Popen] = []
        self.workers: dict[str, subprocess.Popen] = {}

    def start(self) -> None:
        port = self.address.rsplit(":", 1)[1]
        self.procs.append(_dask(["scheduler", "--host", "127.0.0.1", "--port", port,
                                 "--no-dashboard"], self.root / "scheduler.log"))
        for name in ("farm-a", "farm-b"):
            w = _dask(["worker", self.address, "--name", name, "--nthreads", "1",
                       "--nworkers", "1", "--no-dashboard", "--death-timeout", "60",
                       "--preload", "nodegraph.batch.preload",
                       "--local-directory", str(self.root / name)],
                      self.root / f"{name}.log")
            self.procs.append(w)
            self.workers[name] = w
        with distributed.Client(self.address, timeout=90) as c:
            c.wait_for_workers(2, timeout=120)

    def kill_busy_worker(self, client: distributed.Client) -> str:
        """SIGKILL (nanny and worker, like a machine lost) a worker running a task now."""
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            info = client.scheduler_info()["workers"]
            for addr, keys in client.processing().items():
                name = str(info.get(addr, {}).get("name", ""))
                if keys and name in self.workers:
                    _kill(self.workers.pop(name))
                    return name
            time.sleep(0.05)
        raise AssertionError("no worker was busy")

    def close(self) -> None:
        for proc in reversed(self.procs):
            if proc.returncode is None:
                _kill(proc)


@pytest.fixture
def farm(tmp_path: Path) -> Iterator[Farm]:
    f = Farm(tmp_path)
    try:
        f.start()
        yield f
    finally:
        f.close()


def _references(template: Path, frames: dict[str, int], out: Path) -> None:
    """What `rotograph run TEMPLATE --set src.frames=N --out OUT/SHOT` writes per shot, in
    one process with one BLAS thread, as the workers have (many on 2 busy cores crawl)."""
    code = (
        "import json, sys; from pathlib import Path; import test_batch_pack as pack\n"
        "from nodegraph import Graph, Registry; from nodegraph.cli import apply_sets\n"
        "reg = Registry(); pack.register(reg)\n"
        "for shot, n in json.loads(sys.argv[2]).items():\n"
        "    g = Graph.load(sys.argv[1], reg); apply_sets(g, [f'src.frames={n}'])\n"
        "    g.out_dir = Path(sys.argv[3]) / shot; g.evaluate()\n")
    subprocess.run([sys.executable, "-c", code, str(template), json.dumps(frames), str(out)],
                   env=_env(), check=True, timeout=300)


def test_batch_on_a_real_scheduler_survives_a_killed_worker(farm, tmp_path):
    template = tmp_path / "t.graph.json"
    template.write_text(json.dumps(pack.template_document(WORK)))
    frames = {f"s{i}": 10 + i for i in range(N_SHOTS)}
    shots = tmp_path / "shots.csv"
    shots.write_text("shot,src.frames\n" + "".join(f"{s},{n}\n" for s, n in frames.items()))
    out = tmp_path / "out"
    batch = subprocess.Popen(
        [sys.executable, "-m", "nodegraph.cli", "batch", str(template), "--shots", str(shots),
         "--out", str(out), "--scheduler", farm.address, "--pack", PACK, "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(), cwd=tmp_path,
        start_new_session=True)
    try:
        with distributed.Client(farm.address, timeout=60) as watcher:
            # the first worker seen running a shot is killed: waiting for the first shot's
            # line first, a loaded machine's batch could be done with every shot before
            # the watcher looked (seen once at load 7: "no worker was busy")
            victim = farm.kill_busy_worker(watcher)
            lines = list(batch.stderr)  # up to the batch's end
        stdout, _ = batch.communicate(timeout=300)
    finally:
        if batch.poll() is None:
            os.killpg(batch.pid, signal.SIGKILL)
            batch.wait()
    assert batch.returncode == 0, "".join(lines)
    progress = [line for line in lines if line.startswith("[")]  # (Dask logs its retries)
    assert len(progress) == N_SHOTS and all(" done in " in p for p in progress), lines
    assert victim in ("farm-a", "farm-b")
    outcomes = {o["shot"]: o for o in json.loads(stdout.splitlines()[-1])}
    assert {s: o["status"] for s, o in outcomes.items()} == dict.fromkeys(frames, "done")
    _references(template, frames, tmp_path / "ref")
    for shot in frames:
        assert (out / shot / "series.txt").read_bytes() == (
            tmp_path / "ref" / shot / "series.txt").read_bytes(), shot
    # Nothing half-written is left behind by the killed worker: only shot folders + records.
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".s")) == []
    manifest = json.loads((out / "batch-manifest.json").read_text())
    assert all(manifest["shots"][s]["status"] == "done" for s in frames)
