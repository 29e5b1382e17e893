"""Node type declarations: plain data the editor reads to build widgets and the CLI prints."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

PARAM_TYPES = ("float", "int", "bool", "str", "path", "choice", "vec2", "vec3", "color",
               "curve", "json")


@dataclass(frozen=True)
class Keying:
    """How a node's output keys depend on its input keys."""

    kind: str  # "global" | "local" | "window"
    radius: int = 0  # neighbours before each key (and after it, unless `ahead` says)
    ahead: int | None = None  # neighbours after each key; None: `radius`

    @property
    def after(self) -> int:
        return self.radius if self.ahead is None else self.ahead

    def __str__(self) -> str:
        if self.kind != "window":
            return self.kind
        return f"window({self.radius})" if self.ahead is None else \
            f"window({self.radius}, ahead={self.ahead})"


GLOBAL = Keying("global")
LOCAL = Keying("local")


def window(n: int, ahead: int | None = None) -> Keying:
    """Key k of the output depends on the input keys within n neighbours of k; with
    `ahead`, on the n keys before k and `ahead` keys after it (a carry from earlier keys
    is `window(n, ahead=0)`: an edit then re-makes only the keys after it)."""
    if n < 1:
        raise ValueError("window(n) needs n >= 1; use LOCAL for n = 0")
    if ahead is not None and not 0 <= ahead:
        raise ValueError("window(n, ahead) needs ahead >= 0")
    return Keying("window", n, ahead)


@dataclass(frozen=True)
class Input:
    name: str
    type: str
    doc: str = ""
    optional: bool = False
    keyed: bool = False  # for LOCAL/window nodes: this input is consumed key by key


@dataclass(frozen=True)
class Output:
    name: str
    type: str
    doc: str = ""
    keyed: bool = True  # for LOCAL/window nodes; False = produced by `finish`


@dataclass(frozen=True)
class Param:
    name: str
    type: str
    default: Any = None
    min: float | None = None
    max: float | None = None
    choices: tuple[str, ...] | None = None
    widget: str | None = None
    doc: str = ""
    # an output name's suffixes its writer writes (lower case, with the dot): a name with
    # another is refused before anything runs (`outputs.output_name_problems`)
    suffixes: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if self.type not in PARAM_TYPES:
            raise ValueError(f"param {self.name!r}: unknown type {self.type!r} "
                             f"(one of {', '.join(PARAM_TYPES)})")
        if self.type == "choice" and not self.choices:
            raise ValueError(f"param {self.name!r}: a choice needs choices")

    def describe(self) -> dict[str, Any]:
        d: dict[str, Any] = {"name": self.name, "type": self.type, "default": self.default}
        for key in ("min", "max", "choices", "widget", "suffixes"):
            val = getattr(self, key)
            if val is not None:
                d[key] = list(val) if key in ("choices", "suffixes") else val
        d["doc"] = self.doc
        return d


Compute = Callable[..., Mapping[str, Any]]


@dataclass(frozen=True)
class NodeType:
    name: str  # namespaced, e.g. "pack.node"
    category: str
    doc: str
    inputs: tuple[Input, ...] = ()
    outputs: tuple[Output, ...] = ()
    params: tuple[Param, ...] = ()
    compute: Compute | None = None  # (ctx, inputs, params) -> {output: value}
    keying: Keying = GLOBAL
    # Keyed nodes whose window depends on their params: (params) -> the Keying they need,
    # LOCAL or a window no wider than `keying` (which stays the declared, widest one)
    keying_for: Callable[[Mapping[str, Any]], Keying] | None = None
    compute_key: Compute | None = None  # (ctx, key, inputs, params) -> {keyed output: value}
    # Batched form of compute_key: (ctx, keys, inputs, params) -> {key: {keyed output: value}}
    # for every key asked; keyed inputs arrive whole (see docs/node-api.md).
    compute_keys: Compute | None = None
    finish: Compute | None = None  # (ctx, keyed_outputs, inputs, params) -> {other output: value}
    meta: Callable[..., Mapping[str, Any]] | None = None  # (ctx, inputs, params) -> {output: meta}
    bypass: Mapping[str, str] = field(default_factory=dict)  # output <- input when bypassed
    fingerprint: Callable[[Mapping[str, Any]], Any] | None = None  # external state (files)
    # Whether these params make the node write files (default: it has a `files` output).
    # Writers key on the output folder and skip the shared result store.
    writes_files: Callable[[Mapping[str, Any]], bool] | None = None
    # The inputs these params make the node read (default: every input). A linked input it
    # does not read is neither evaluated for it nor part of its cache key, and reaches its
    # compute as None: e.g. in-betweening that interpolates reads the trace, not the footage
    # its tracking modes need, so the footage's sync need not run before it.
    reads: Callable[[Mapping[str, Any]], Iterable[str]] | None = None

    def __post_init__(self) -> None:
        if "." not in self.name:
            raise ValueError(f"node type {self.name!r} must be namespaced, e.g. 'pack.name'")
        for group in (self.inputs, self.outputs, self.params):
            names = [p.name for p in group]
            if len(set(names)) != len(names):
                raise ValueError(f"node type {self.name!r} declares a name twice: {names}")
        if self.keying is GLOBAL or self.keying.kind == "global":
            if self.compute is None:
                raise ValueError(f"node type {self.name!r} needs a compute function")
        else:
            if self.compute_key is None and self.compute_keys is None:
                raise ValueError(f"keyed node type {self.name!r} needs compute_key(s)")
            if not any(i.keyed for i in self.inputs):
                raise ValueError(f"keyed node type {self.name!r} declares no keyed input")
            if any(not o.keyed for o in self.outputs) and self.finish is None:
                raise ValueError(f"node type {self.name!r}: non-keyed outputs need `finish`")
        ins, outs = {i.name for i in self.inputs}, {o.name for o in self.outputs}
        for out, inp in self.bypass.items():
            if out not in outs or inp not in ins:
                raise ValueError(f"node type {self.name!r}: bypass {out} <- {inp} names no port")

    def writes(self, params: Mapping[str, Any]) -> bool:
        if self.writes_files is not None:
            return bool(self.writes_files(params))
        return self.can_write

    @cached_property
    def can_write(self) -> bool:
        """Whether some params make this type write files (False: `writes` never holds, so
        a pass over a big graph's writers skips its nodes without asking)."""
        return self.writes_files is not None or any(o.type == "files" for o in self.outputs)

    def unread(self, params: Mapping[str, Any]) -> frozenset[str]:
        """The inputs these params make the node not read (see `reads`)."""
        if self.reads is None:
            return frozenset()
        return frozenset(i.name for i in self.inputs) - frozenset(self.reads(params))

    @property
    def is_keyed(self) -> bool:
        return self.keying.kind != "global"

    def input(self, name: str) -> Input | None:
        return next((p for p in self.inputs if p.name == name), None)

    def output(self, name: str) -> Output | None:
        return next((p for p in self.outputs if p.name == name), None)

    def param(self, name: str) -> Param | None:
        return next((p for p in self.params if p.name == name), None)

    def defaults(self) -> dict[str, Any]:
        return {p.name: _copy(p.default) for p in self.params}

    def describe(self) -> dict[str, Any]:
        """The declaration as plain data (for `rotograph nodes --json` and the editor)."""
        return {
            "name": self.name, "category": self.category, "doc": self.doc,
            "keying": str(self.keying),
            "inputs": [{"name": i.name, "type": i.type, "doc": i.doc, "optional": i.optional,
                        "keyed": i.keyed} for i in self.inputs],
            "outputs": [{"name": o.name, "type": o.type, "doc": o.doc} for o in self.outputs],
            "params": [p.describe() for p in self.params],
        }


def _copy(value: Any) -> Any:
    """Defaults are shared declarations: hand each node its own copy of mutable ones."""
    import copy

    return copy.deepcopy(value) if isinstance(value, (list, dict)) else value
