import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"


@pytest.fixture
def engine_registry():
    import engine_nodes

    engine_nodes.CALLS.clear()
    engine_nodes.KEY_CALLS.clear()
    engine_nodes.BATCH_CALLS.clear()
    engine_nodes.BATCH_SIZES.clear()
    return engine_nodes.registry()


@pytest.fixture(scope="module")
def client():
    """A local Dask cluster of 2 worker processes, one per test module that asks for it."""
    distributed = pytest.importorskip("distributed")
    import logging

    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=logging.ERROR)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="session")
def detection_cache(tmp_path_factory):
    """One pose-detection cache for the session, filled with every frame of the four demo
    views once (keyed by video content: the shipped copies and ../shared's share it). It
    becomes the default cache (ROTOGRAPH_DETECTIONS) of everything run after, processes
    started by tests included, so no test writes the user's ~/.cache."""
    import os

    from nodegraph.document import graph_from_document

    cache = tmp_path_factory.mktemp("detections")
    os.environ["ROTOGRAPH_DETECTIONS"] = str(cache)
    graph_from_document(_demo_detect_doc(cache), ROOT).evaluate("d.report")
    return cache


def _demo_detect_doc(cache: Path) -> dict:
    """detect_pose over every frame of the four demo views, unsynced, no swap fixing."""
    return {"format": "rotograph.graph", "version": 1, "links": [], "nodes": {"d": {
        "type": "rotoscope.detect_pose", "params": {
            "videos": str(ROOT / "graphs" / "data" / "real" / "cam*.mp4"), "frames": "all",
            "sync": "none", "swaps": "off", "cache_dir": str(cache)}}}}


@pytest.fixture(scope="session")
def demo_detections(detection_cache):
    """(Detections, rig): every frame of the four demo views, unsynced, and the demo's
    calibration fitted to their sizes (read-only: tests derive copies)."""
    from nodegraph.document import graph_from_document
    from nodes.anim.rig import fit_rig
    from nodes.rotoscope.rig_import import read_rig

    g = graph_from_document(_demo_detect_doc(detection_cache), ROOT)
    g.evaluate("d.report")
    dets = g.outputs("d")["detections"]
    calib = ROOT / "graphs" / "data" / "real" / "Calib.qca.txt"
    rig, _ = fit_rig(read_rig(str(calib)), {n: v.size for n, v in dets.views.items()})
    return dets, rig
