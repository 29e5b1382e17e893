"""The README's node reference is generated from the registry and must be current."""

from pathlib import Path

from nodegraph.cli import nodes_markdown
from nodegraph.registry import default_registry

ROOT = Path(__file__).resolve().parents[1]


def test_node_reference_is_current():
    want = nodes_markdown(default_registry().types())
    have = (ROOT / "docs" / "nodes.md").read_text()
    assert have == want, "docs/nodes.md is stale: run `rotograph nodes --markdown > docs/nodes.md`"


def test_readme_opens_with_the_two_commands():
    text = (ROOT / "README.md").read_text().splitlines()
    start = text.index("```bash")
    first, second = text[start + 1], text[start + 2]
    assert "pip install" in first and "rotograph run graphs/walk_cycle.graph.json" in first
    assert "pytest" in second
    assert text[start + 3] == "```"
    ci = (ROOT / ".ci" / "run").read_text()
    assert "README.md" in ci  # CI runs the README's own lines
