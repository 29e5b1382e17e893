"""value_hash of reports by column (hashing's _plain_all) equals the per-value walk's:
the hashes key the store and the per-key caches, so they must not move."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nodegraph import hashing


def _report(rng, n, vary=None):
    joints = ["Hips", "Spine", "Chest", "Neck"]
    per_key = {}
    for k in range(n):
        e = {"reproj_px": {j: float(rng.normal()) for j in joints},
             "missing": [], "mode": "ok", "n": k}
        odd = k % 4 == 1
        if odd and vary == "order":
            e = dict(reversed(e.items()))
        elif odd and vary == "keys":
            e["extra"] = 1.0
        elif odd and vary == "tuple":
            e["missing"] = ("front", 1)
        elif odd and vary == "nested":
            e["missing"] = [[1, 2], [3, [4]]]
        elif odd and vary == "nan":
            e["reproj_px"]["Hips"] = math.nan
        elif odd and vary == "bool":
            e["n"] = True
        elif odd and vary == "int_keys":
            e["reproj_px"] = {1: 1.0, 2: 2.0}
        elif odd and vary == "array":
            e["missing"] = np.zeros(2)
        elif odd and vary == "empty":
            e = {}
        per_key[k] = e
    return {"keyframes": n, "per_key": per_key, "views": ["front", "side"]}


def _per_value(values):
    return [hashing._plain(x) for x in values]


@pytest.mark.parametrize("vary", [None, "order", "keys", "tuple", "nested", "nan", "bool",
                                  "int_keys", "array", "empty"])
@pytest.mark.parametrize("n", [0, 1, 2, 40])
def test_by_column_hashes_as_per_value(vary, n, monkeypatch):
    rng = np.random.default_rng(n)
    rep = _report(rng, n, vary)
    fast = hashing.value_hash(rep)
    monkeypatch.setattr(hashing, "_plain_all", _per_value)
    assert hashing.value_hash(rep) == fast


def test_a_report_hashes_as_it_always_did():
    rep = {"per_key": {k: {"b": [1.5, 2], "a": {"y": 1.0, "x": k}} for k in range(3)},
           "mode": "ok", "n": 3}
    assert hashing.value_hash(rep).hex() == EXPECTED


EXPECTED = "a35fe790d52ce86c557aee44bc2ad77b"
