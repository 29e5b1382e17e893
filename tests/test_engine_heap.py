"""heap.keep_freed_memory: freed C-heap memory is served again without new page faults."""

from __future__ import annotations

import resource

import numpy as np
import pytest

from nodegraph.heap import keep_freed_memory


def _faults() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def test_a_freed_block_is_reused_without_page_faults():
    if not keep_freed_memory():
        pytest.skip("not glibc, or malloc tuned by the environment")
    a = np.ones(1_000_000)  # 8 MB: over glibc's default mmap threshold, its own mapping
    del a
    before = _faults()
    b = np.ones(1_000_000)  # touches every page: 1,954 faults if mapped afresh
    assert _faults() - before < 200
    assert b.sum() == 1_000_000


def test_the_environments_malloc_settings_stand(monkeypatch):
    monkeypatch.setenv("MALLOC_ARENA_MAX", "2")
    assert keep_freed_memory.__wrapped__() is False
