"""The engine knows no animation: `nodegraph/` names no port type, node type, category or
param of the node packs — not in its code, strings, comments or docstrings. Viewers,
colours and menu order for the packs' types are declared by the packs themselves."""

from __future__ import annotations

import io
import re
import tokenize
from pathlib import Path

from nodegraph.registry import BUILTIN_PORT_TYPES, Registry

ROOT = Path(__file__).resolve().parents[1]
ENGINE = ROOT / "nodegraph"

# Param names of the packs that are also plain engine/programming words (a file, a frame
# of the render loop, a mode, a name...): these say nothing about animation.
GENERIC = {
    "at", "amount", "axis", "centre", "closed", "curve", "distance", "every", "factor", "file",
    "filename", "fix", "floor", "format", "fps", "frame", "frames", "grid", "height", "keys",
    "kind", "method", "mode", "name", "offset", "overwrite", "plot", "png", "points", "preset",
    "samples", "save", "scale", "source", "step", "table", "tolerance", "unit", "view",
    "views", "width", "iterations", "alpha", "dictionary", "loss", "marker", "placement",
    "follow", "square", "stack", "unchecked", "rotation", "plane", "path", "json",
    "output", "editing", "overrides", "fov", "holds", "marks", "lift", "feet", "aim", "accent",
}


def pack_words() -> set[str]:
    import nodes

    reg = Registry()
    nodes.register(reg)
    builtin = {n for n, _ in BUILTIN_PORT_TYPES}
    words = set(reg.port_types()) - builtin
    for nt in reg.types():
        words |= {nt.name, nt.category, nt.name.rsplit(".", 1)[-1]}
        words |= {p.name for p in nt.params}
    return {w for w in words if w not in GENERIC and w not in builtin}


def texts(path: Path) -> list[tuple[int, str, str]]:
    """(line, kind, text) of every name, string and comment token of a module."""
    out = []
    for tok in tokenize.generate_tokens(io.StringIO(path.read_text()).readline):
        if tok.type in (tokenize.NAME, tokenize.STRING, tokenize.COMMENT):
            out.append((tok.start[0], tokenize.tok_name[tok.type], tok.string))
    return out


def test_the_pack_vocabulary_is_known():
    words = pack_words()
    # the words the editor used to know, as a check that the list is the real one
    assert {"trace", "video", "poseset", "clip", "timing", "slopes", "knots", "lam",
            "rotoscope", "rotoscope.stick_trace", "stick_trace", "solve"} <= words


def test_nodegraph_names_no_animation_word():
    words = pack_words()
    pattern = re.compile(r"(?<![\w.])(" + "|".join(sorted(map(re.escape, words), key=len,
                                                            reverse=True)) + r")(?![\w])")
    found = []
    for path in sorted(ENGINE.rglob("*.py")):
        for line, kind, text in texts(path):
            if kind == "NAME":
                if text in words and not _attribute_of_a_library(path, line, text):
                    found.append(f"{path.relative_to(ROOT)}:{line}: name {text!r}")
                continue
            for m in pattern.finditer(text):
                found.append(f"{path.relative_to(ROOT)}:{line}: {m.group(1)!r} in {kind.lower()}")
    assert not found, "animation words in nodegraph/:\n" + "\n".join(found)


def _attribute_of_a_library(path: Path, line: int, name: str) -> bool:
    """`np.clip` and the like are the library's word, not the packs'."""
    text = path.read_text().splitlines()[line - 1]
    return re.search(rf"\b(np|numpy|math|cv2)\.{re.escape(name)}\b", text) is not None
