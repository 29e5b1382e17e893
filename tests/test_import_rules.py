"""The layering of docs/design.md ("Layers"), checked on the source: the engine never
imports the packs, only the editor and the packs' viewers import the GUI toolkit, the
stage modules import the maths layer and never another stage, no import cycle among
`nodes/` modules, and no private name is imported from another module."""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import networkx as nx
import pytest

ROOT = Path(__file__).resolve().parents[1]
TREES = ("nodegraph", "nodes", "graphs", "bench", "tests")
STAGES = ("nodes.rotoscope", "nodes.editing", "nodes.output")
GUI = "dearpygui"


@dataclass(frozen=True)
class Import:
    module: str  # the importing module
    target: str  # the imported module (a name imported from a package counts as its module)
    names: tuple[str, ...]  # names imported from it (empty for `import x`)
    line: int
    type_only: bool  # under `if TYPE_CHECKING:` (annotations only, never run)

    def __str__(self) -> str:
        return f"{self.module}:{self.line} imports {self.target}"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[0] == "tests" or parts[0] == "bench":  # run as scripts / by pytest's rootdir
        parts = parts[1:] or parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_module(dotted: str) -> bool:
    base = ROOT.joinpath(*dotted.split("."))
    return base.with_suffix(".py").is_file() or (base / "__init__.py").is_file()


def _type_checking_lines(tree: ast.AST) -> set[int]:
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for stmt in node.body:
                lines.update(range(stmt.lineno, (stmt.end_lineno or stmt.lineno) + 1))
    return lines


def _imports_of(path: Path) -> list[Import]:
    module = _module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    typed = _type_checking_lines(tree)
    out: list[Import] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [Import(module, a.name, (), node.lineno, node.lineno in typed)
                    for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            names = tuple(a.name for a in node.names)
            subs = [f"{target}.{n}" for n in names if _is_module(f"{target}.{n}")]
            for t in subs or [target]:
                out.append(Import(module, t, names, node.lineno, node.lineno in typed))
    return out


def _files(*trees: str) -> list[Path]:
    return sorted(p for t in trees for p in (ROOT / t).rglob("*.py")
                  if "__pycache__" not in p.parts)


@pytest.fixture(scope="module")
def imports() -> list[Import]:
    return [i for p in _files(*TREES) for i in _imports_of(p)]


def _top(name: str) -> str:
    return name.split(".")[0]


def test_the_engine_never_imports_the_packs(imports):
    bad = [str(i) for i in imports if _top(i.module) == "nodegraph" and _top(i.target) in
           ("nodes", "graphs")]
    assert not bad, "nodegraph/ is the engine; it reaches packs only through the registry"


def test_only_the_editor_and_the_packs_viewers_import_the_gui_toolkit(imports):
    def allowed(module: str) -> bool:
        parts = module.split(".")
        return (module.startswith("nodegraph.editor") or "viewers" in parts
                or parts[0] in ("editor", "gui") or module.startswith("test_editor")
                or module.startswith("gui."))

    bad = [str(i) for i in imports if _top(i.target) == GUI and not allowed(i.module)]
    assert not bad, "dearpygui only in nodegraph/editor/ and the packs' viewers/ packages"


def test_no_import_cycle_among_the_pack_modules(imports):
    g = nx.DiGraph()
    for i in imports:
        if _top(i.module) == "nodes" and _top(i.target) == "nodes" and not i.type_only:
            g.add_edge(i.module, i.target)
    g.remove_edges_from(nx.selfloop_edges(g))
    # a package's __init__ importing its own submodules is how a package exports: not a cycle
    g.remove_edges_from([(a, b) for a, b in list(g.edges) if b.startswith(a + ".")])
    cycles = list(nx.simple_cycles(g))
    assert not cycles, f"import cycles: {cycles}"


def test_stage_modules_import_downward_only(imports):
    """A stage (rotoscope, editing, output) stands on nodes.anim and the engine; it never
    imports another stage (what two stages share belongs in nodes.anim)."""
    def stage(module: str) -> str | None:
        return next((s for s in STAGES if module == s or module.startswith(s + ".")), None)

    bad = [str(i) for i in imports if stage(i.module) and stage(i.target)
           and stage(i.module) != stage(i.target)]
    bad += [str(i) for i in imports if i.module.startswith("nodes.anim")
            and stage(i.target) is not None]
    assert not bad, "stage modules import nodes.anim and nodegraph, never another stage"


def test_no_private_name_is_imported_from_another_module(imports):
    bad = [f"{i}: {n}" for i in imports for n in i.names
           if n.startswith("_") and not n.startswith("__")
           and _top(i.target) in ("nodes", "nodegraph", "graphs")]
    assert not bad, "make the name public or move the code that needs it"


def test_the_checks_see_the_tree():
    """The rules above read real imports (a parser that found nothing would pass them all)."""
    found = {(i.module, i.target) for p in _files("nodes") for i in _imports_of(p)}
    assert ("nodes.rotoscope.solve", "nodes.rotoscope.analytic_solve") in found
    assert ("nodes.rotoscope.constrained_fit", "nodes.anim.rig") in found


def test_node_modules_declare_at_module_level():
    """One declaration style (docs/design.md §2): `NAME = NodeType(...)` at module level and
    `NODE_TYPES = [NAME, ...]`, not a list built by a function."""
    bad = []
    for path in _files(*(s.replace(".", "/") for s in STAGES)):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in tree.body:
            if (isinstance(node, ast.Assign) and len(node.targets) == 1
                    and getattr(node.targets[0], "id", "") == "NODE_TYPES"
                    and not (isinstance(node.value, ast.List)
                             and all(isinstance(e, ast.Name) for e in node.value.elts))):
                bad.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not bad, "declare each node at module level and list the names"
