"""Graph documents (`*.graph.json`): validate, migrate, load and save atomically.

A document is data: loading never imports, unpickles or evaluates anything it names;
node types come only from the registry. Unknown node types load as placeholders that
keep their params and links and are written back unchanged.

`repair=True` (the editor, `rotograph check`) opens a document that a strict load refuses
for one link or one value: each bad link is dropped and named in its node's notes (on the
node it led into, else the one it left; `g.load_notes` when it names no node of the
graph); each bad param value leaves the default in the node's params, the value as read
kept (`extra["bad_params"]`, written back until the param is set) and said on the node,
whose evaluation fails saying it. What makes no graph at all (not JSON, `nodes` not an
object, a bad node id) is refused still."""

from __future__ import annotations

import difflib
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .collector import collector_paused
from .errors import ConnectionRefused, GraphFormatError, NodeGraphError, ParamError
from .fileio import UnreadableFile, atomic_write, clean_orphan_temps, read_bounded
from .graph import NODE_ID, Graph, NodeInstance, split_ref
from .params import bad_value_notes, coerce, json_kind, short_repr
from .registry import Registry

FORMAT = "rotograph.graph"
VERSION = 1
MAX_BYTES = 64 * 1024 * 1024
MAX_NODES, MAX_LINKS = 100_000, 400_000
_NODE_KEYS = {"type", "params", "pos", "bypass", "mute"}
# a node's extras that loading makes and saving handles itself (not written as read)
_LOAD_KEYS = ("unknown_params", "bad_params", "dropped_links")


def _v0_to_v1(doc: dict[str, Any]) -> dict[str, Any]:
    """Draft documents (version 0) held links as {"from": …, "to": …} objects."""
    links = []
    old = doc.get("links", [])
    if not isinstance(old, list):
        raise GraphFormatError(f"links: a list of links, not {json_kind(old)}")
    for i, lk in enumerate(old):
        if not isinstance(lk, dict) or "from" not in lk or "to" not in lk:
            raise GraphFormatError(f"links[{i}]: a version 0 link is {{'from': …, 'to': …}}")
        links.append([lk["from"], lk["to"]])
    return {**doc, "version": 1, "links": links}


MIGRATIONS: dict[int, Callable[[dict[str, Any]], dict[str, Any]]] = {0: _v0_to_v1}


def migrate(doc: dict[str, Any]) -> dict[str, Any]:
    version = doc.get("version")
    if isinstance(version, bool) or not isinstance(version, int):
        raise GraphFormatError(f"version: expected an integer, got {version!r}")
    if version > VERSION:
        raise GraphFormatError(f"this graph is format version {version}, newer than this "
                               f"rotograph reads ({VERSION}): upgrade rotograph to open it")
    if version < 0:
        raise GraphFormatError(f"version: {version} is not a valid version")
    while doc["version"] < VERSION:
        doc = MIGRATIONS[doc["version"]](doc)
    return doc


def parse_document(text: str | bytes, source: str = "graph") -> dict[str, Any]:
    if len(text) > MAX_BYTES:
        raise GraphFormatError(f"{source}: larger than {MAX_BYTES // 2**20} MiB")
    try:
        doc = json.loads(text, parse_constant=_reject_constant, parse_float=_float,
                         parse_int=_int, object_pairs_hook=_object)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise GraphFormatError(f"{source}: not valid JSON ({exc})") from None
    except RecursionError:
        raise GraphFormatError(f"{source}: nested too deeply") from None
    check_size(doc, source)
    try:
        check_values(doc)
    except GraphFormatError as exc:
        raise GraphFormatError(f"{source}: {exc}{_line_hint(text, exc)}") from None
    if not isinstance(doc, dict):
        raise GraphFormatError(f"{source}: a graph document is a JSON object")
    if doc.get("format") != FORMAT:
        raise GraphFormatError(f"{source}: format is {doc.get('format')!r}, expected {FORMAT!r}")
    try:
        return migrate(doc)
    except GraphFormatError as exc:  # "version 2, newer than …" named no file
        raise GraphFormatError(f"{source}: {exc}") from None


def check_size(doc: Any, source: str) -> None:
    """A document of more nodes or links than any graph is refused at once: walked,
    checked and placed (or drawn by the editor) they took minutes and printed a line each
    (1,000,000 nodes: `check` 42 s, `run` 83 s). Five times the 20,000-node chain the
    scale bench measures."""
    if not isinstance(doc, dict):
        return
    for what, most in (("nodes", MAX_NODES), ("links", MAX_LINKS)):
        items = doc.get(what)
        if isinstance(items, dict | list) and len(items) > most:
            raise GraphFormatError(f"{source}: {len(items):,} {what}, more than a graph "
                                   f"document may hold ({most:,})")


def _reject_constant(name: str) -> Any:
    """NaN / Infinity, which Python's json writes and JSON has not: a marker, so that
    `check_values` names the node and param where it is (was: the document only)."""
    bad = _Bad(name)
    bad.why = ("is not a finite number (JSON has no NaN or Infinity, though Python's json "
               "writes them): give a number")
    return bad


# --- values that cannot round-trip -----------------------------------------------------
# The JSON parser hands these back as markers; `check_values` then names where they are
# (the parser's hooks cannot know). A document that loads must save and load again equal.

MAX_INT_DIGITS = 64  # beyond any machine integer or hash; Python refuses 4,300 anyway


class _Bad(str):
    """A number token that cannot be kept: non-finite float, giant integer."""

    why = ""


class _Object(dict):
    duplicates: tuple[str, ...] = ()


def _float(token: str) -> Any:
    x = float(token)
    if math.isfinite(x):
        return x
    bad = _Bad(token)
    bad.why = "is not a finite number (it would be saved as Infinity, which JSON has not)"
    return bad


def _int(token: str) -> Any:
    if len(token.lstrip("-")) <= MAX_INT_DIGITS:
        return int(token)
    bad = _Bad(token[:20] + "…")
    bad.why = f"is an integer of {len(token.lstrip('-'))} digits (at most {MAX_INT_DIGITS})"
    return bad


def _object(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    d = _Object(pairs)
    if len(d) != len(pairs):
        seen: set[str] = set()
        d.duplicates = tuple(k for k, _ in pairs if k in seen or seen.add(k))  # type: ignore
    return d


def check_values(v: Any, where: str = "") -> None:
    """GraphFormatError naming the place of anything a save could not write back the same:
    non-finite numbers, giant integers, a key given twice (a node id twice), lone
    surrogates in text, values that are not JSON."""
    at = where or "document"
    if isinstance(v, _Bad):
        raise GraphFormatError(f"{at}: {str(v)!r} {v.why}")
    if isinstance(v, str):
        _check_text(v, at)
    elif isinstance(v, float):
        if not math.isfinite(v):
            raise GraphFormatError(f"{at}: {v!r} is not a finite number")
    elif isinstance(v, int) and not isinstance(v, bool):
        if abs(v) >= 10 ** MAX_INT_DIGITS:
            raise GraphFormatError(f"{at}: an integer of more than {MAX_INT_DIGITS} digits")
    elif isinstance(v, dict):
        dups = getattr(v, "duplicates", ())
        if dups:
            what = "node id" if where == "nodes" else "key"
            raise GraphFormatError(f"{at}: {what} {dups[0]!r} appears more than once (a "
                                   "save would silently keep only the last)")
        for k, x in v.items():
            if not isinstance(k, str):
                raise GraphFormatError(f"{at}: key {k!r} is not text")
            _check_text(k, at)
            check_values(x, f"{where}.{k}" if where else k)
    elif isinstance(v, (list, tuple)):
        for i, x in enumerate(v):
            check_values(x, f"{at}[{i}]")
    elif v is not None and not isinstance(v, bool):
        raise GraphFormatError(f"{at}: {type(v).__name__} is not a JSON value")


def _check_text(s: str, at: str) -> None:
    try:
        s.encode("utf-8")
    except UnicodeEncodeError:
        raise GraphFormatError(f"{at}: text holds a lone UTF-16 surrogate (\\ud800-"
                               "\\udfff), which a UTF-8 file cannot hold") from None


def _line_hint(text: str | bytes, exc: GraphFormatError) -> str:
    """', line N' where the offending token first appears (best effort)."""
    import re

    m = re.search(r"'(.+?)'", str(exc))
    if m is None:
        return ""
    raw = text.decode("utf-8", "replace") if isinstance(text, bytes) else text
    token = m.group(1).rstrip("…")
    if "appears more than once" in str(exc):
        hits = [h.start() for h in re.finditer(re.escape(json.dumps(token)) + r"\s*:", raw)]
        at = hits[1] if len(hits) > 1 else -1
    else:
        at = raw.find(token)
    return f" (line {raw.count(chr(10), 0, at) + 1})" if at >= 0 else ""


def node_problems(g: Graph, nid: str) -> list[str]:
    """What loading kept of one node but cannot use: an unknown node type, unknown params.

    A typo in a param name (`bvh.file` for `filename`) leaves the default in force, so it is
    said (by `run`, `check` and the editor) with the nearest real name.
    """
    node = g.nodes[nid]
    if node.type is None:
        return [f"{nid}: unknown node type {node.type_name!r} (kept as placeholder)"] \
            + [f"{nid}: {line}" for line in dropped_link_notes(g, nid)]
    return [f"{nid}: {line}" for line in load_notes(g, nid)]


def load_notes(g: Graph, nid: str) -> list[str]:
    """Everything loading kept of one node but cannot use, without the node id (the editor
    shows them on the node): unknown params, bad values, links dropped on opening."""
    node = g.nodes[nid]
    bad = bad_value_notes(node.type, node.extra.get("bad_params", {})) if node.type else []
    return unknown_param_notes(g, nid) + bad + dropped_link_notes(g, nid)


def dropped_link_notes(g: Graph, nid: str) -> list[str]:
    return [f"link {src} -> {dst} dropped on opening ({why}); link it again or leave it "
            "out: the graph is saved without it"
            for src, dst, why in g.nodes[nid].extra.get("dropped_links", [])]


def unknown_param_notes(g: Graph, nid: str) -> list[str]:
    """A known node's params the file names but its type lacks, each with the nearest real
    name (without the node id: the editor shows them on the node itself)."""
    node = g.nodes[nid]
    unknown = node.extra.get("unknown_params", {})
    if node.type is None or not unknown:
        return []
    known = [q.name for q in node.type.params]
    notes = []
    for p, v in unknown.items():
        near = difflib.get_close_matches(p, known, n=1)
        hint = f"; did you mean {near[0]!r}?" if near else ""
        notes.append(f"unknown parameter {p!r} = {v!r} (kept, not used{hint})")
    return notes


def loaded_problems(g: Graph) -> list[str]:
    """What loading kept but cannot use, node by node (see node_problems), then the links
    dropped that name no node of the graph."""
    return [line for nid in g.nodes for line in node_problems(g, nid)] \
        + list(g.load_notes)


def graph_from_document(doc: Any, base_dir: str | Path | None = None,
                        registry: Registry | None = None, repair: bool = False) -> Graph:
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise GraphFormatError(f"not a {FORMAT} document")
    check_values(doc)
    return _graph_from_checked(migrate(dict(doc)), base_dir, registry, repair)


def _graph_from_checked(doc: dict[str, Any], base_dir: str | Path | None,
                        registry: Registry | None, repair: bool) -> Graph:
    """The graph of a document whose values are checked and whose version is migrated
    (`parse_document` does both: a load walked every value of the file twice)."""
    g = Graph(registry, base_dir)
    doc = g.registry.upgrade(doc)  # the packs' own renames and splits of node types
    nodes = doc.get("nodes", {})
    if not isinstance(nodes, dict):
        raise GraphFormatError("nodes: expected an object of node id -> node")
    for nid, spec in nodes.items():
        g._insert_node(_node_from_spec(g, nid, spec, repair))
    links = doc.get("links", [])
    if not isinstance(links, list):
        if not repair:
            raise GraphFormatError("links: expected a list of [source, destination] pairs")
        _drop_link(g, ["?", "?"], f"links: expected a list of pairs, got {json_kind(links)}")
        links = []
    for i, lk in enumerate(links):
        try:
            _load_link(g, i, lk)
        except _LinkFault as exc:
            if not repair:
                raise
            _drop_link(g, lk, exc.reason)
    while True:
        try:
            _check_acyclic(g, links)
            break
        except _OnLoop as loop:
            if not repair:
                raise GraphFormatError(str(loop)) from None
            g._unlink(loop.dst)  # the first listed link on the loop, until none is left
            _drop_link(g, [loop.src, loop.dst], str(loop))
    meta = doc.get("meta", {})
    if not isinstance(meta, dict):
        raise GraphFormatError("meta: expected an object")
    g.meta = meta
    g.extra = {k: v for k, v in doc.items()
               if k not in ("format", "version", "nodes", "links", "meta")}
    return g


def _drop_link(g: Graph, lk: Any, why: str) -> None:
    """Note a link left out by a repairing load on the node it led into (else the node it
    left, else the graph): nothing the file held is dropped unsaid."""
    if not (isinstance(lk, list) and len(lk) == 2):
        g.load_notes.append(f"links entry {short_repr(lk)} dropped on opening ({why})")
        return
    pair = [str(p) for p in lk]
    for ref in (pair[1], pair[0]):
        nid = ref.partition(".")[0]
        if nid in g.nodes:
            g.nodes[nid].extra.setdefault("dropped_links", []).append([*pair, why])
            return
    g.load_notes.append(f"link {pair[0]} -> {pair[1]} dropped on opening ({why})")


def _node_from_spec(g: Graph, nid: Any, spec: Any, repair: bool = False) -> NodeInstance:
    where = f"nodes.{nid}"
    if not isinstance(nid, str) or not NODE_ID.match(nid):
        raise GraphFormatError(f"{where}: node ids use letters, digits, '_' or '-'")
    if not isinstance(spec, dict):
        raise GraphFormatError(f"{where}: expected an object")
    type_name = spec.get("type")
    if not isinstance(type_name, str) or not type_name:
        raise GraphFormatError(f"{where}.type: expected a node type name")
    params = spec.get("params", {})
    if not isinstance(params, dict):
        raise GraphFormatError(f"{where}.params: expected an object")
    pos = spec.get("pos", [0, 0])
    if (not isinstance(pos, list) or len(pos) != 2
            or not all(_finite_number(c) for c in pos)):
        raise GraphFormatError(f"{where}.pos: expected [x, y] numbers")
    flags = {}
    for flag in ("bypass", "mute"):
        v = spec.get(flag, False)
        if not isinstance(v, bool):
            raise GraphFormatError(f"{where}.{flag}: expected true or false")
        flags[flag] = v
    extra = {k: v for k, v in spec.items() if k not in _NODE_KEYS}
    nt = g.registry.get(type_name)
    if nt is None:  # keep everything as read; it is written back unchanged
        return NodeInstance(nid, type_name, None, dict(params), (float(pos[0]), float(pos[1])),
                            extra=extra, **flags)
    values = nt.defaults()
    for name, value in params.items():
        p = nt.param(name)
        if p is None:
            extra.setdefault("unknown_params", {})[name] = value
            continue
        try:
            values[name] = coerce(p, value)
        except ParamError as exc:
            if not repair:
                raise GraphFormatError(f"{where}.params.{exc}") from None
            extra.setdefault("bad_params", {})[name] = value  # the default stays in force
    return NodeInstance(nid, type_name, nt, values, (float(pos[0]), float(pos[1])),
                        extra=extra, **flags)


class _LinkFault(GraphFormatError):
    """A links entry that cannot be loaded; `reason` is the message without its place,
    for the note a repairing load leaves on the node."""

    def __init__(self, where: str, reason: str) -> None:
        super().__init__(f"{where}: {reason}")
        self.reason = reason


def _load_link(g: Graph, i: int, lk: Any) -> None:
    if (not isinstance(lk, list) or len(lk) != 2 or not all(isinstance(p, str) for p in lk)):
        raise _LinkFault(f"links[{i}]", "expected [\"node.output\", \"node.input\"]")
    src, dst = lk
    try:
        s_node, d_node = split_ref(src)[0], split_ref(dst)[0]
        for n in (s_node, d_node):
            if n not in g.nodes:
                raise ConnectionRefused(f"no node {n!r}")
        if g.nodes[s_node].is_placeholder or g.nodes[d_node].is_placeholder:
            if dst in g._links:
                raise ConnectionRefused(f"{dst} is already linked from {g._links[dst]}")
            # Ports of an unknown type cannot be checked: keep the link as written.
            if s_node == d_node:
                raise ConnectionRefused("it would make a cycle")
        else:
            g._check_connect(src, dst, cycles=False)  # loops: once for the whole graph
    except ConnectionRefused as exc:
        raise _LinkFault(f"links[{i}] ({src} -> {dst})", str(exc)) from None
    g._link(src, dst, mark=False)


def _check_acyclic(g: Graph, links: list[Any]) -> None:
    """One pass over the whole graph (a per-link reachability walk is quadratic): a loop
    names the first listed link on it."""
    import networkx as nx

    if nx.is_directed_acyclic_graph(g.dag):
        return
    cycle = nx.find_cycle(g.dag)
    on_loop = {(a, b) for a, b, *_ in cycle}
    path = " -> ".join([cycle[0][0]] + [b for _, b, *_ in cycle])
    for i, lk in enumerate(links):
        if not (isinstance(lk, list) and len(lk) == 2 and g._links.get(lk[1]) == lk[0]):
            continue  # not loaded (a repairing load dropped it)
        src, dst = lk
        if (split_ref(src)[0], split_ref(dst)[0]) in on_loop:
            raise _OnLoop(f"links[{i}] ({src} -> {dst}): it would make a cycle ({path})",
                          src, dst)
    raise GraphFormatError(f"the links make a cycle ({path})")


class _OnLoop(GraphFormatError):
    """A loaded link on a loop (`src`, `dst`): refused, or dropped by a repairing load."""

    def __init__(self, message: str, src: str, dst: str):
        super().__init__(message)
        self.src, self.dst = src, dst


def _finite_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def graph_to_document(g: Graph) -> dict[str, Any]:
    nodes: dict[str, Any] = {}
    for nid, node in g.nodes.items():
        spec: dict[str, Any] = {"type": node.type_name}
        params = dict(node.params)
        params.update(node.extra.get("bad_params", {}))  # as read, until the param is set
        params.update(node.extra.get("unknown_params", {}))
        spec["params"] = params
        spec["pos"] = [_num(node.pos[0]), _num(node.pos[1])]
        if node.bypass:
            spec["bypass"] = True
        if node.mute:
            spec["mute"] = True
        for k, v in node.extra.items():
            if k not in _LOAD_KEYS:
                spec[k] = v
        nodes[nid] = spec
    doc: dict[str, Any] = {"format": FORMAT, "version": VERSION, "nodes": nodes,
                           "links": [[s, d] for s, d in g.links()], "meta": g.meta}
    doc.update(g.extra)
    return doc


def _num(x: float) -> float | int:
    # integral positions are written as integers, but only where a float holds them exactly
    return int(x) if float(x).is_integer() and abs(x) < 2**53 else x


def document_text(g: Graph, compact: bool = False) -> str:
    """The document as JSON text; GraphFormatError naming the place of a value JSON
    cannot hold (NaN, infinity…), before anything is written. `compact`: no indentation
    and no spaces, written by json's C encoder (~4x faster than the indented text, which
    only its Python encoder writes): for the autosave's side file, which no one reads.

    Serialising builds the whole document as live objects (a dict per node, its params,
    its pos): nothing cyclic is made, so a collection inside it only walks the heap. At
    20,000 nodes a full collection fell inside every save, ~7 us a node on top of 28 at
    1,000-5,000 nodes, where the allocations stayed under its threshold (see collector);
    the editor's autosave, which serialises on the render thread, ran 140 collections
    (0.4 s) a 20,000-node graph."""
    with collector_paused():
        doc = graph_to_document(g)
        check_values(doc)
        if compact:
            return json.dumps(doc, ensure_ascii=False, allow_nan=False,
                              separators=(",", ":")) + "\n"
        return json.dumps(doc, indent=2, ensure_ascii=False, allow_nan=False) + "\n"


def save_graph(g: Graph, path: Path | None) -> Path:
    if path is None:
        raise NodeGraphError("no file to save to: give a path")
    with collector_paused():  # (as document_text has it; the collection owed comes after)
        text = document_text(g)  # serialise first: a failure here leaves the old file alone
    atomic_write(path, text)
    clean_orphan_temps(Path(path).parent, recursive=False)  # a killed save's temp files
    g.path = path
    g.saved_version = g.version
    return path


def read_document_file(path: Path) -> bytes:
    """A graph file's bytes, bounded: a device, pipe or folder, or a file over MAX_BYTES,
    is a GraphFormatError naming it (`/dev/zero` as a template read forever)."""
    try:
        return read_bounded(path, MAX_BYTES, "graph document")
    except FileNotFoundError:
        raise GraphFormatError(f"{path}: no such file") from None
    except UnreadableFile as exc:
        raise GraphFormatError(str(exc)) from None
    except OSError as exc:
        raise GraphFormatError(f"{path}: cannot read ({exc.strerror})") from None


def load_graph(path: Path, registry: Registry | None = None, repair: bool = False) -> Graph:
    data = read_document_file(path)
    with collector_paused():  # every object made here stays alive: see collector
        doc = parse_document(data, str(path))
        try:
            g = _graph_from_checked(doc, path.parent.resolve(), registry, repair)
        except GraphFormatError as exc:
            raise GraphFormatError(f"{path}: {exc}") from None
    g.path = path
    return g
