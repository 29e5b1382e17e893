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
    return engine_nodes.registry()
