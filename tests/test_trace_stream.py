"""A trace file is parsed one keyframe at a time (nodes.anim.trace): the same trace, the
same per-key digests and the same errors as json.loads of the whole document, whatever
the file's layout."""

from __future__ import annotations

import json

import pytest

from nodes.anim.trace import TraceFormatError, read_trace, trace_from_dict

SEG = [[1.0, 2.0], [3.5, 4.25]]


def _key(frame, **extra):
    return {"frame": frame, "segments": {"front": {"Hips": SEG, "Spine": [[0.0, 0.0], [1.0, 9.0]]},
                                         "side": {"Hips": [[5.0, 1.0], [2.0, 2.0]]}},
            "twist": {"Hips": 3.0}, "root": {"front": [10.5, 20.0]}, **extra}


def _doc(keys):
    return {"format": "rotograph.trace", "version": 1, "skeleton": "humanoid17",
            "views": {"front": {"source": "f.mp4", "size": [640, 480]},
                      "side": {"source": "s.mp4", "size": [640, 480]}},
            "keyframes": keys}


def _whole(path, kept=None, made=None):
    """The parse as it was: json.loads of the whole document, then trace_from_dict."""
    try:
        d = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        return f"{path}: not valid JSON ({e})"
    except RecursionError:
        return f"{path}: nested too deeply"
    try:
        return trace_from_dict(d, kept, made)
    except TraceFormatError as e:
        return f"{path}: {e}"


def _read(path, kept=None, made=None):
    try:
        return read_trace(path, kept, made)
    except TraceFormatError as e:
        return str(e)


def _same(path):
    made_a: dict = {}
    made_b: dict = {}
    a, b = _read(path, None, made_a), _whole(path, None, made_b)
    if isinstance(b, str):
        assert a == b
        return
    assert a == b and a.views == b.views and a.skeleton == b.skeleton
    assert list(a.keyframes) == list(b.keyframes)
    for k in a.keyframes:
        x, y = a.keyframes[k], b.keyframes[k]
        assert x.to_dict() == y.to_dict() and x.content_key() == y.content_key()
    assert list(made_a) == list(made_b)  # the per-key digests an edit is matched by
    return a


KEYS = [_key(3), _key(8, provenance={"front": {"Hips": "interpolated"}}), _key(20)]
TEXTS = {
    "indented": json.dumps(_doc(KEYS), indent=1),
    "compact": json.dumps(_doc(KEYS), separators=(",", ":")),
    "spaced": json.dumps(_doc(KEYS)).replace(",", " ,\n\t").replace(":", " :\r\n "),
    "keyframes first": json.dumps({"keyframes": KEYS, **{k: v for k, v in _doc([]).items()
                                                         if k != "keyframes"}}),
    "keyframes twice": json.dumps(_doc([_key(1)]))[:-1] + ', "keyframes": '
                       + json.dumps(KEYS) + "}",
    "header after": json.dumps(_doc(KEYS))[:-1] + ', "skeleton": "other"}',
    "no keyframes": json.dumps({k: v for k, v in _doc([]).items() if k != "keyframes"}),
    "empty keyframes": json.dumps(_doc([])),
    "empty spaced": json.dumps(_doc([])).replace("[]", "[ \n ]"),
    "keyframes not a list": json.dumps(_doc({"0": 1})),
    "trailing data": json.dumps(_doc(KEYS)) + " x",
    "trailing space": json.dumps(_doc(KEYS)) + " \n",
    "truncated": json.dumps(_doc(KEYS))[:-40],
    "bad separator": json.dumps(_doc(KEYS)).replace("}, {", "} {", 1),
    "trailing comma": json.dumps(_doc(KEYS)).replace("]}", ",]}"),
    "bom": "\ufeff" + json.dumps(_doc(KEYS)),
    "not an object": json.dumps([_doc(KEYS)]),
    "nan": json.dumps(_doc(KEYS)).replace("10.5", "NaN"),
    "a bad key": json.dumps(_doc([_key(3), {"segments": {}}, _key(9)])),
    "a key twice": json.dumps(_doc([_key(3), _key(3)])),
    "a degenerate key": json.dumps(_doc([_key(3), {"frame": 4, "segments": {
        "front": {"Hips": [[1.0, 1.0], [1.0, 1.0]]}}}])),
    "a bad key, then keyframes again": json.dumps(_doc([{"frame": "x"}]))[:-1]
                                       + ', "keyframes": ' + json.dumps(KEYS) + "}",
    "bad version": json.dumps(dict(_doc(KEYS), version=99)),
    "bad views": json.dumps(dict(_doc(KEYS), views=[1])),
    "deep": json.dumps(_doc(KEYS))[:-2] + ", " + "[" * 100_000 + "]" * 100_000 + "]}",
}


@pytest.mark.parametrize("name", sorted(TEXTS))
def test_every_layout_reads_as_the_whole_document_does(tmp_path, name):
    path = tmp_path / "t.trace.json"
    path.write_text(TEXTS[name])
    _same(path)


def test_an_edit_reuses_the_kept_keys_as_before(tmp_path):
    path = tmp_path / "a.trace.json"
    path.write_text(TEXTS["indented"])
    made: dict = {}
    first = read_trace(path, None, made)
    edited = dict(_doc(KEYS[:2] + [_key(20, twist={"Hips": 4.0})]))
    again = tmp_path / "b.trace.json"
    again.write_text(json.dumps(edited, indent=1))
    made2: dict = {}
    second = read_trace(again, made, made2)
    assert second.keyframes[3] is first.keyframes[3]  # kept: not parsed anew
    assert second.keyframes[8] is first.keyframes[8]
    assert second.keyframes[20] is not first.keyframes[20]
    assert second.keyframes[20].twist == {"Hips": 4.0}


def test_the_keys_share_their_names(tmp_path):
    """Each keyframe is decoded alone, so json does not share the names' strings between
    keys; the parse does (one string per name, not one per key: ~2.5 KB a key)."""
    path = tmp_path / "t.trace.json"
    path.write_text(TEXTS["indented"])
    keys = list(read_trace(path).keyframes.values())
    for a, b in zip(keys, keys[1:], strict=False):
        for v in a.segments:
            assert list(a.segments[v]) == list(b.segments[v])
            for x, y in zip(a.segments[v], b.segments[v], strict=True):
                assert x is y
        assert all(x is y for x, y in zip(a.twist, b.twist, strict=True))
        assert all(x is y for x, y in zip(a.root, b.root, strict=True))
        assert all(x is y for x, y in zip(a.segments, b.segments, strict=True))


def test_a_written_trace_is_never_decoded_whole(tmp_path, monkeypatch):
    """The layout `write_trace` writes (header, then the keyframes last) is read one
    keyframe at a time: the whole document's objects (~1.5x the parsed keys) are never
    all alive."""
    from nodes.anim import trace as tr

    path = tmp_path / "t.trace.json"
    tr.write_trace(trace_from_dict(_doc(KEYS)), path)
    monkeypatch.setattr(tr.json, "loads", lambda *a, **k: pytest.fail("decoded whole"))
    made: dict = {}
    got = read_trace(path, None, made)
    assert got == trace_from_dict(_doc(KEYS)) and len(made) == len(KEYS)


def _problems_as_before(key, views, skeleton):
    """validate_key's per-view part as it was: every segment link by link."""
    import numpy as np

    problems = []
    links = set(skeleton.links)
    for view, segs in key.segments.items():
        info = views.get(view)
        arr = np.array(list(segs.values()), float).reshape(-1, 2, 2)
        short = (np.linalg.norm(arr[:, 1] - arr[:, 0], axis=1) < 1e-6).tolist()
        for li, (link, s) in enumerate(segs.items()):
            if link not in links:
                problems.append(f"view {view!r}: unknown link {link!r} "
                                f"(skeleton {skeleton.name!r} has no such traceable link)")
                continue
            if short[li]:
                problems.append(f"view {view!r}: link {link!r} has a zero-length segment")
            if info is not None:
                w, h = info.size
                for end, p in zip(("joint", "tip"), s, strict=True):
                    if not (0 <= p[0] <= w and 0 <= p[1] <= h):
                        problems.append(f"view {view!r}: link {link!r} {end} ({p[0]:.1f}, "
                                        f"{p[1]:.1f}) is outside the {w}x{h} image")
        if info is not None:
            missing = [n for n in skeleton.links if n not in segs]
            if missing and segs:
                problems.append(f"view {view!r}: missing links {', '.join(missing)}")
    return problems


@pytest.mark.parametrize("seed", range(12))
def test_a_keys_problems_are_those_of_every_segment_checked(seed, monkeypatch):
    """validate_key checks a view's segments as one array and reports link by link only
    a view with something to say: the same problems, in the same order."""
    import numpy as np

    from nodes.anim import trace as trace_module
    from nodes.anim.skeleton import humanoid17
    from nodes.anim.trace import Trace, TraceKey, ViewInfo, validate_key, validate_trace

    rng = np.random.default_rng(seed)
    skel = humanoid17()
    views = {"front": ViewInfo("front", "", (640, 480)), "side": ViewInfo("side", "", (320, 240))}
    names = list(skel.links)
    clean, keys, wants = 0, [], {}
    for _ in range(40):
        segs = {}
        odd = rng.choice([0.0, 0.0, 0.03, 0.1])  # how often a link is wrong: often never
        for v in ("front", "side", "top")[:rng.integers(1, 4)]:
            chosen = [n for n in names if rng.random() >= odd]
            if rng.random() < odd:
                chosen.append("Tail")
            pts = {n: rng.uniform(-20, 660, size=(2, 2)) if rng.random() < odd
                   else rng.uniform(0, 239, size=(2, 2)) for n in chosen}
            for n in chosen:
                if rng.random() < odd / 2:
                    pts[n][1] = pts[n][0]  # zero length
            segs[v] = {n: p.tolist() for n, p in pts.items()}
        key = TraceKey(frame=len(keys), segments=segs, root={})
        keys.append(key)
        got = validate_key(key, views, skel)
        want = [f"view {v!r} is not one of the trace's views" for v in key.segments
                if v not in views]
        want += [f"view {v!r} has no segments" for v in views if v not in key.segments]
        want += _problems_as_before(key, views, skel)
        assert got == want
        clean += not got
        wants[key.frame] = want
        moved = key.with_points(key.segments, {})  # no parsed arrays: gathered anew
        assert validate_key(moved, views, skel) == want
    assert 0 < clean < 40  # keys with nothing to say, and keys with problems
    # the whole trace: its clean views found for all keys at once, in blocks of 3
    trace = Trace("humanoid17", views, {k.frame: k for k in keys})
    monkeypatch.setattr(trace_module, "CLEAN_BLOCK", 3)
    assert validate_trace(trace, skel) == {f: w for f, w in wants.items() if w}
