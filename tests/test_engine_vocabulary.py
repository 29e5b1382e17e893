"""The engine knows no animation: `nodegraph/`'s code names no port type, node type,
category or param of the node packs (viewers, colours and menu order for the packs' types
are declared by the packs themselves). Prose (comments, docstrings) may use English words
such as "clip" or "timing", but no pack identifier (a node type, `stick_trace`, `poseset`)."""

from __future__ import annotations

import io
import re
import tokenize
from pathlib import Path

from nodegraph.declare import PARAM_TYPES
from nodegraph.registry import BUILTIN_PORT_TYPES, Registry

ROOT = Path(__file__).resolve().parents[1]
ENGINE = ROOT / "nodegraph"

# Pack words that are also plain English/engine words (an output, a path param...).
GENERIC = {"output", "editing", "path", "json", "files", "report", "image"}
# Param names that engine code may quote for its own reasons (a node's file, a format).
GENERIC_PARAMS = {"file", "filename", "format", "name", "mode", "kind", "method", "frame",
                  "frames", "fps", "overwrite", "save", "plot", "png", "table", "width",
                  "height", "source", "scale", "step", "offset", "size", "unit", "overrides",
                  "keys"}  # a Keyed value's keys


def pack_words() -> set[str]:
    """Port types, node types (full and short names) and categories of the packs: named
    nowhere in the engine, not even in a comment."""
    reg = _pack_registry()
    builtin = {n for n, _ in BUILTIN_PORT_TYPES}
    words = set(reg.port_types()) - builtin
    for nt in reg.types():
        words |= {nt.name, nt.category, nt.name.rsplit(".", 1)[-1]}
    return words - GENERIC - builtin


def pack_params() -> set[str]:
    """The packs' param names: never quoted by the engine (that is looking one up by name)."""
    engine = GENERIC_PARAMS | set(PARAM_TYPES) | {n for n, _ in BUILTIN_PORT_TYPES}
    return {p.name for nt in _pack_registry().types() for p in nt.params} - engine


def _pack_registry() -> Registry:
    import nodes

    reg = Registry()
    nodes.register(reg)
    return reg


def texts(path: Path) -> list[tuple[int, str, str]]:
    """(line, kind, text) of every name, string and comment token of a module."""
    out = []
    for tok in tokenize.generate_tokens(io.StringIO(path.read_text()).readline):
        if tok.type in (tokenize.NAME, tokenize.STRING, tokenize.COMMENT):
            out.append((tok.start[0], tokenize.tok_name[tok.type], tok.string))
    return out


def test_the_pack_vocabulary_is_known():
    # the words the editor used to know, as a check that the lists are the real ones
    assert {"trace", "video", "poseset", "clip", "timing", "rotoscope",
            "rotoscope.stick_trace", "stick_trace", "solve"} <= pack_words()
    assert {"slopes", "knots", "lam", "points"} <= pack_params()


def test_nodegraph_names_no_animation_word():
    words = pack_words()
    pattern = re.compile(r"(?<![\w.])(" + "|".join(sorted(map(re.escape, words), key=len,
                                                            reverse=True)) + r")(?![\w])")
    params = pack_params()
    found = []
    for path in sorted(ENGINE.rglob("*.py")):
        for line, kind, text in texts(path):
            # the editor looked params up by name (slopes, overrides, points): never again.
            # (The batch runner's own options may share a word with some node's param.)
            editor = ENGINE / "editor" in path.parents
            if editor and kind == "STRING" and _literal(text) in params:
                found.append(f"{path.relative_to(ROOT)}:{line}: param name {text}")
            if kind == "NAME":
                if text in words and not _attribute_of_a_library(path, line, text):
                    found.append(f"{path.relative_to(ROOT)}:{line}: name {text!r}")
                continue
            prose = kind == "COMMENT" or text.lstrip("rRbBuU").startswith(('"""', "'''"))
            for m in pattern.finditer(text):
                if prose and not _identifier(m.group(1)):
                    continue
                found.append(f"{path.relative_to(ROOT)}:{line}: {m.group(1)!r} in {kind.lower()}")
    assert not found, "animation words in nodegraph/:\n" + "\n".join(found)


def _attribute_of_a_library(path: Path, line: int, name: str) -> bool:
    """`np.clip` and the like are the library's word, not the packs'."""
    text = path.read_text().splitlines()[line - 1]
    return re.search(rf"\b(np|numpy|math|cv2)\.{re.escape(name)}\b", text) is not None


def _literal(token: str) -> str:
    """The text of a plain string literal token ('' for f-strings and the like)."""
    m = re.fullmatch(r"[rRbB]?(['\"])(.*)\1", token, re.S)
    return m.group(2) if m else ""


def _identifier(word: str) -> bool:
    """A pack word that is no English word: dotted, underscored, with digits, or coined."""
    return bool(re.search(r"[._0-9]", word)) or word in {"poseset", "rotoscope"}
