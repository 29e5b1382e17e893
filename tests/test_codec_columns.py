"""The codec's by-column check of many values (FAST_COLUMNS) writes exactly what the walk
per value writes: same JSON tree, same arrays, byte for byte; and it decodes back."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from nodegraph.batch import value_codec as codec
from nodegraph.hashing import value_hash
from nodegraph.keyed import Keyed


@dataclasses.dataclass
class Bone:
    name: str
    offset: tuple[float, float, float]


@dataclasses.dataclass
class Rig:
    name: str
    bones: tuple[Bone, ...]


@dataclasses.dataclass
class Key:
    frame: int
    rig: object
    segments: dict
    extra: object


codec.register_dataclass(Bone, "test.columns.Bone")
codec.register_dataclass(Rig, "test.columns.Rig")
codec.register_dataclass(Key, "test.columns.Key")


def _both(value, monkeypatch):
    out = []
    for fast in (False, True):
        monkeypatch.setattr(codec, "FAST_COLUMNS", fast)
        tree, arrays = codec.encode(value)
        out.append((json.dumps(tree, allow_nan=False),
                    [(a.dtype.str, a.shape, a.tobytes()) for a in arrays]))
    assert out[0] == out[1]
    back = codec.decode(*codec.encode(value))
    assert value_hash(back) == value_hash(value)  # decoded faithfully, as the store checks
    if isinstance(value, Keyed):  # and each key's value by content, not by its kept hash
        assert list(back) == list(value)
        assert value_hash({k: back[k] for k in back}) == value_hash({k: value[k] for k in value})
    return back


def _segments(rng, names, shape=(2, 2), dtype=np.float64):
    return {n: rng.normal(size=shape).astype(dtype) for n in names}


NAMES = ["Hips", "Spine", "Chest", "Neck"]


def _keyed(values):
    return Keyed(dict(enumerate(values)), {"skeleton": "s"})


def test_one_shape_and_a_shared_object(monkeypatch):
    rng = np.random.default_rng(1)
    rig = Rig("r", (Bone("a", (0.0, 1.0, 2.0)), Bone("b", (1.0, 1.5, -2.0))))
    v = _keyed([Key(i, rig, _segments(rng, NAMES), {"twist": float(i), "ok": True})
                for i in range(40)])
    back = _both(v, monkeypatch)
    assert all(back[k].rig is back[0].rig for k in back)
    assert np.array_equal(back[7].segments["Neck"], v[7].segments["Neck"])


@pytest.mark.parametrize("vary", ["key_order", "missing_key", "bool_int", "none", "dtype",
                                  "array_shape", "ragged", "nan", "zero_d", "text",
                                  "nested", "empty_dict", "tuple_list", "np_scalar",
                                  "all_ints"])
@pytest.mark.parametrize("first_odd", [False, True])
def test_values_that_differ_somewhere(vary, first_odd, monkeypatch):
    rng = np.random.default_rng(2)
    values = []
    for i in range(60):
        seg = _segments(rng, NAMES)
        extra: object = {"a": 1.0, "b": [1, 2, 3], "c": "x"}
        odd = i % 3 == (0 if first_odd else 1)
        if odd and vary == "key_order":
            seg = dict(sorted(seg.items()))
        elif odd and vary == "missing_key":
            seg.pop("Neck")
        elif odd and vary == "bool_int":
            extra = {"a": 1.0, "b": [True, 2, 3], "c": "x"}
        elif odd and vary == "none":
            extra = None
        elif odd and vary == "dtype":
            seg["Hips"] = seg["Hips"].astype(np.float32)
        elif odd and vary == "array_shape":
            seg["Hips"] = np.zeros((3, 2))
        elif odd and vary == "ragged":
            extra = {"a": 1.0, "b": [1, 2], "c": "x"}
        elif vary == "nan":
            extra = {"a": math.nan if odd else 1.0, "b": [1, 2, 3], "c": "x"}
        elif vary == "zero_d":
            seg = {n: np.array(float(i)) for n in NAMES}
        elif odd and vary == "text":
            extra = {"a": "1.0", "b": [1, 2, 3], "c": "x"}
        elif vary == "nested":
            extra = {"a": {"deep": {"er": [i, {"x": float(i)}] if odd else [i, None]}}}
        elif odd and vary == "empty_dict":
            extra = {}
        elif odd and vary == "tuple_list":
            extra = {"a": 1.0, "b": (1, 2, 3), "c": "x"}
        elif vary == "np_scalar":
            extra = {"a": np.float32(i) if odd else 1.0}
        elif vary == "all_ints":  # of one type (a run) in some keys only
            extra = {"a": 1, "b": 2, "c": True if odd else 3}
        values.append(Key(i, None, seg, extra))
    v = _keyed(values)
    back = _both(v, monkeypatch)
    assert [back[k].frame for k in back] == list(range(60))
    assert list(back[1].segments) == list(v[1].segments)


def test_objects_met_twice_or_repeated_across_keys(monkeypatch):
    bone = Bone("a", (0.0, 1.0, 2.0))
    rigs = [Rig(f"r{i % 5}", (bone, Bone("b", (1.0, 2.0, 3.0)))) for i in range(40)]
    v = _keyed([Key(i, rigs[i], {}, rigs[(i + 1) % 40] if i % 7 == 0 else None)
                for i in range(40)])
    back = _both(v, monkeypatch)
    assert back[3].rig.bones[0] is back[4].rig.bones[0]


def test_many_shapes_and_small_values(monkeypatch):
    many = _keyed([{f"k{i}": float(i)} for i in range(80)])  # 80 shapes: per key
    _both(many, monkeypatch)
    _both(_keyed([{"a": 1}]), monkeypatch)
    _both(_keyed([{"a": 1}, {"a": 2}]), monkeypatch)
    _both(_keyed([[], []]), monkeypatch)
    _both({i: {"ratio": float(i), "units": "mm", "root": [0.0, 1.0, 2.0]} for i in range(50)},
          monkeypatch)
    _both({i: {"ratio": float(i), "root": [0.0, 1.0] if i % 2 else [0.0, 1.0, 2.0]}
           for i in range(50)}, monkeypatch)


def test_keys_that_only_look_alike(monkeypatch):
    class Name(str):
        pass

    values = [{"a": 1.0, "b": 2.0} for _ in range(40)]
    values[5] = {Name("a"): 1.0, "b": 2.0}
    with pytest.raises(codec.Uncodable):
        _both(_keyed(values), monkeypatch)
    values[5] = {True: 1.0, "b": 2.0}
    _both(_keyed(values), monkeypatch)


@pytest.mark.parametrize("layout", ["halves", "interleaved", "three"])
def test_two_shared_objects_as_from_two_chunks(layout, monkeypatch):
    """A keyed value put together from two chunks: each half's keys share their own
    (equal, not identical) rig, so the value writes two in its shared list."""
    rng = np.random.default_rng(3)

    def rig():
        return Rig("r", (Bone("a", (0.0, 1.0, 2.0)), Bone("b", (1.0, 1.5, -2.0))))

    rigs = [rig(), rig(), rig()]
    n = 50

    def which(i):
        if layout == "halves":
            return 0 if i < 30 else 1
        if layout == "interleaved":
            return (i // 5) % 2
        return i % 3

    v = _keyed([Key(i, rigs[which(i)], _segments(rng, NAMES), None) for i in range(n)])
    back = _both(v, monkeypatch)
    for i in (1, n - 1):
        assert (back[0].rig is back[i].rig) == (which(0) == which(i))


@pytest.mark.parametrize("elsewhere", ["extra", "both_rigs", "first_key"])
def test_shared_objects_whose_insides_are_met_elsewhere(elsewhere, monkeypatch):
    """Two rigs the keys share, one holding a bone also met elsewhere in the value: which
    objects end up shared depends on the order the walk meets them, so the columns must
    give way to the walk per key there."""
    bone = Bone("a", (0.0, 1.0, 2.0))
    rigs = [Rig("r", (Bone("b", (1.0, 2.0, 3.0)),)), Rig("r", (bone,))]
    if elsewhere == "both_rigs":
        rigs[0] = Rig("r", (bone,))

    def extra(i):
        if elsewhere == "first_key":
            return bone if i == 0 else None
        return bone if i == 37 else None

    v = _keyed([Key(i, rigs[0 if i < 20 else 1], {}, extra(i)) for i in range(40)])
    _both(v, monkeypatch)
