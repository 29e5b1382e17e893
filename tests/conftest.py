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
    """One pose-detection cache for the session: the demo's frames are detected once
    (keyed by video content, so the shipped copies and ../shared's share entries)."""
    return tmp_path_factory.mktemp("detection_cache")
