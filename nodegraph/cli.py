"""The `rotograph` command: run, check, nodes, edit (and pack-provided commands)."""

from __future__ import annotations

import argparse
import glob
import json
import sys
import time
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from .collector import collector_paused
from .document import loaded_problems
from .errors import GraphFormatError, NodeGraphError
from .fileio import windows_root
from .graph import Graph
from .outputs import (
    check_out_dir,
    output_name_clashes,
    output_name_problems,
    refused_output_names,
)
from .progress import CliProgress
from .registry import default_registry

COMMANDS_GROUP = "rotograph.commands"


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    extra = {ep.name: ep for ep in entry_points(group=COMMANDS_GROUP)}
    if argv and argv[0] in extra:
        return int(extra[argv[0]].load()(argv[1:]) or 0)
    args = _parser(sorted(extra)).parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except NodeGraphError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a folder that cannot be made, a disk that is full
        where = f" {exc.filename}" if exc.filename else ""
        print(f"error: cannot read or write{where}: {exc.strerror or exc}", file=sys.stderr)
        return 2


def _parser(extra: list[str]) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="rotograph", description="Evaluate and edit rotograph node graphs.",
        epilog=("more commands: " + ", ".join(extra)) if extra else None)
    sub = p.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="evaluate a graph headless")
    run.add_argument("graph", type=Path)
    run.add_argument("--set", dest="sets", action="append", default=[], metavar="NODE.PARAM=VALUE",
                     help="override a parameter (repeatable)")
    run.add_argument("--out", type=Path, default=None, help="folder for written files (./out)")
    run.add_argument("--allow-outside", action="store_true",
                     help="let nodes write outside --out (absolute or '..' file names in the "
                          "graph); off by default so a graph file cannot write anywhere")
    run.add_argument("--stats", action="store_true", help="print per-node stats as JSON")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(func=cmd_run)

    check = sub.add_parser("check", help="load and validate a graph without evaluating it")
    check.add_argument("graph", type=Path)
    check.add_argument("--allow-outside", action="store_true",
                       help="output names outside --out are no problem (as `run --allow-outside`)")
    check.set_defaults(func=cmd_check)

    nodes = sub.add_parser("nodes", help="list node types with ports and params")
    fmt = nodes.add_mutually_exclusive_group()
    fmt.add_argument("--json", action="store_true")
    fmt.add_argument("--markdown", action="store_true")
    nodes.set_defaults(func=cmd_nodes)

    edit = sub.add_parser("edit", help="open the node editor")
    edit.add_argument("graph", type=Path, nargs="?")
    edit.add_argument("--screenshot", type=Path, help="render, save a PNG and exit")
    edit.add_argument("--frames", type=int, default=10, help="frames to render before the shot")
    edit.add_argument("--size", default="1600x900", help="window size WxH")
    edit.set_defaults(func=cmd_edit)

    batch = sub.add_parser("batch", help="evaluate a template over many shots on Dask")
    batch.add_argument("template", type=Path)
    batch.add_argument("--shots", type=Path, required=True, metavar="SHOTS.csv|DIR",
                       help="CSV (columns shot, NODE.PARAM...) or a folder of shot .json files")
    batch.add_argument("--set", dest="sets", action="append", default=[],
                       metavar="NODE.PARAM=VALUE", help="override for every shot (repeatable)")
    batch.add_argument("--out", type=Path, default=Path("out"), help="output folder (./out)")
    batch.add_argument("--workers", type=int, default=2, help="local worker processes (2)")
    batch.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="use a running cluster")
    batch.add_argument("--force", action="store_true", help="re-run finished shots too")
    batch.add_argument("--pack", dest="packs", action="append", default=[],
                       metavar="MODULE:FUNCTION", help="extra node pack for the workers")
    batch.add_argument("--cache", type=Path, default=None,
                       help="shared result store folder (OUT/.rotograph-cache)")
    batch.add_argument("--cache-limit", default="20G", metavar="SIZE",
                       help="size cap of the result store; least recently used entries are "
                            "evicted beyond it (500M, 20G, 'none'; default 20G)")
    batch.add_argument("--no-cache", action="store_true", help="no shared result store")
    batch.add_argument("--no-chunks", action="store_true",
                       help="never split a shot's keyed nodes across workers")
    batch.add_argument("--json", action="store_true", help="print the outcomes as JSON")
    batch.add_argument("--quiet", action="store_true", help="no progress bar")
    batch.set_defaults(func=cmd_batch)
    return p


def cmd_batch(args: argparse.Namespace) -> int:
    from .batch.eviction import parse_size
    from .batch.runner import BatchOptions, run_batch, summary_table

    opts = BatchOptions(template=args.template, shots=args.shots, out=args.out, sets=args.sets,
                        workers=args.workers, scheduler=args.scheduler, force=args.force,
                        packs=args.packs, store=args.cache, use_store=not args.no_cache,
                        store_limit=parse_size(args.cache_limit),
                        chunking=not args.no_chunks, progress=False if args.quiet else None)
    report = run_batch(opts)
    if args.json:
        for note in report.notes:  # stdout holds the JSON alone
            print(note, file=sys.stderr)
        print(json.dumps([{"shot": o.name, "status": o.status, "seconds": round(o.seconds, 4),
                           "files": o.files, "errors": o.errors} for o in report.outcomes]))
    else:
        print(summary_table(report))
    return 1 if report.failed else 0


def apply_sets(g: Graph, sets: list[str]) -> None:
    for item in sets:
        ref, eq, value = item.partition("=")
        node, dot, param = ref.partition(".")
        if not eq or not dot or not node or not param:
            raise NodeGraphError(f"--set {item!r}: expected NODE.PARAM=VALUE")
        g.set_param(node, param, value, from_text=True)


def typed_from_here(g: Graph, item: str) -> str:
    """A `--set` of a file the node reads, as typed in the shell: a relative path the
    working folder holds (tab completion gives those) is that file, made absolute; else it
    is the graph's folder's, as paths in the graph file are."""
    ref, eq, value = item.partition("=")
    node, _, param = ref.partition(".")
    nt = g.nodes[node].type if node in g.nodes else None
    decl = next((p for p in nt.params if p.name == param), None) if nt is not None else None
    if not eq or decl is None or decl.type != "path" or not value.strip():
        return item
    typed = Path(value).expanduser()
    if typed.is_absolute() or g.base_dir.resolve() == Path.cwd().resolve():
        return item
    here = Path.cwd() / typed
    if here.exists() or glob.glob(str(here)):
        return f"{ref}={here}"
    return item


def cmd_run(args: argparse.Namespace) -> int:
    try:
        g = Graph.load(args.graph)
    except GraphFormatError as exc:
        raise GraphFormatError(f"{exc} (`rotograph check {args.graph}` lists every problem; "
                               "`rotograph edit` opens the graph to fix them)") from None
    for line in fold_repeats(loaded_problems(g)):
        print(f"warning: {line}", file=sys.stderr)
    apply_sets(g, [typed_from_here(g, item) for item in args.sets])
    g.out_dir = check_out_dir(args.out if args.out is not None else Path.cwd() / "out")
    g.allow_outside = bool(args.allow_outside)
    refused = refused_outputs(g, g.allow_outside)
    if refused:  # said now, not after the solve (as `rotograph batch` does)
        for line in fold_repeats(refused):
            print(f"error: {line}", file=sys.stderr)
        print(f"nothing evaluated: {len(refused)} output name(s) its writers would refuse "
              "(fix them in the graph or the --set)", file=sys.stderr)
        return 1
    bar = CliProgress(enabled=False if args.quiet else None)
    t0 = time.perf_counter()
    try:
        g.evaluate(progress=bar, raise_errors=False)
    finally:
        bar.close()
    elapsed = time.perf_counter() - t0
    failures = g.errors
    for nid in g.topological():
        node = g.nodes[nid]
        if node.type is None:
            continue
        for out in node.type.outputs:
            if out.type == "files":
                for path in g.value(f"{nid}.{out.name}") or []:
                    print(f"{nid}: wrote {path}")
        for w in g.warnings(nid):
            print(f"warning: {nid}: {w}", file=sys.stderr)
    for f in failures.values():
        if f.upstream is None:
            print(f"error: {f.node}: {f.message}", file=sys.stderr)
    skipped = [f.node for f in failures.values() if f.upstream is not None]
    if skipped:
        print(f"not evaluated (upstream failed): {', '.join(skipped)}", file=sys.stderr)
    if args.stats:
        print(json.dumps({"seconds": round(elapsed, 6), "nodes": g.stats}, sort_keys=True))
    elif not args.quiet:
        print(f"evaluated {len(g.nodes)} nodes in {elapsed:.2f} s"
              + (f", {len(failures)} failed" if failures else ""), file=sys.stderr)
    return 1 if failures else 0


def cmd_check(args: argparse.Namespace) -> int:
    with collector_paused():  # a big graph's check only builds live objects: see collector
        return _check(args)


def _check(args: argparse.Namespace) -> int:
    from .document import load_graph

    g = load_graph(args.graph, repair=True)  # every bad link and value, not the first
    problems = loaded_problems(g)
    for nid, node in g.nodes.items():
        if node.type is None:
            continue
        linked = g.inputs_of(nid)
        for inp in node.type.inputs:
            if not inp.optional and inp.name not in linked:
                problems.append(f"{nid}.{inp.name}: required input is not connected")
        problems += _path_problems(nid, node, args.allow_outside)
    problems += [f"{nid}.{name}: {why}" for nid, name, why in output_name_clashes(g.nodes)]
    for line in fold_repeats(problems):
        print(line)
    print(f"{args.graph}: {len(g.nodes)} nodes, {len(g.links())} links, "
          f"{len(problems)} problem(s)")
    return 1 if problems else 0


def fold_repeats(lines: list[str], most: int = 20) -> list[str]:
    """`NODE: message` lines, a message said of more than `most` nodes folded after its
    first `most` into one line counting the rest: a file of 100,000 placeholder nodes
    printed 100,000 lines."""
    said: dict[str, list[str]] = {}
    for line in lines:
        said.setdefault(line.partition(": ")[2] or line, []).append(line)
    out = []
    for line in lines:
        same = said[line.partition(": ")[2] or line]
        if len(same) <= most:
            out.append(line)
        elif line is same[0]:
            out += same[:most]
            rest = [x.partition(": ")[0] for x in same[most:]]
            out.append(f"{rest[0]} and {len(rest) - 1:,} more: {line.partition(': ')[2]}"
                       if len(rest) > 1 else same[most])
    return out


def _path_problems(nid: str, node: Any, allowed: bool) -> list[str]:
    """The files the node reads named by a Windows drive or share (nothing here has one),
    and its output names that `run` would refuse (outside --out, a folder, too long, a
    Windows path): said before anything is evaluated, not after an hour of solving."""
    out = [f"{nid}.{p.name}: {node.params[p.name]!r} is a Windows path (a drive or a "
           "network share): give the path on this system (relative paths are taken from "
           "the graph's folder)" for p in node.type.params
           if p.type == "path" and isinstance(node.params.get(p.name), str)
           and windows_root(node.params[p.name])]
    return out + [f"{nid}.{name}: {why}" + (" (`rotograph run` refuses it unless run with "
                                           "--allow-outside)" if outside else "")
                  for name, outside, why in output_name_problems(node, allowed)]


def refused_outputs(g: Graph, allowed: bool) -> list[str]:
    """`NODE.PARAM: why` for each output name of a node that will run that its writer
    would refuse: `run` stops on them before evaluating."""
    return [f"{nid}.{name}: {why}" + (" (run with --allow-outside to allow this)"
                                      if outside else "")
            for nid, name, outside, why in refused_output_names(g.nodes, allowed)]


def cmd_nodes(args: argparse.Namespace) -> int:
    reg = default_registry()
    if args.json:
        print(json.dumps([t.describe() for t in reg.types()], indent=2, default=str))
    elif args.markdown:
        print(nodes_markdown(reg.types()), end="")
    else:
        for t in reg.types():
            d = t.describe()
            ins = ", ".join(f"{i['name']}:{i['type']}" for i in d["inputs"]) or "-"
            outs = ", ".join(f"{o['name']}:{o['type']}" for o in d["outputs"]) or "-"
            first = t.doc.splitlines()[0] if t.doc else ""
            print(f"{t.name}  [{t.category}, {d['keying']}]  {first}")
            print(f"    in: {ins}    out: {outs}")
            for p in d["params"]:
                print(f"    {p['name']} ({p['type']}, default {p['default']!r}): {p['doc']}")
    return 0


def nodes_markdown(types: list[Any]) -> str:
    lines = ["# Node reference", "",
             "Generated by `rotograph nodes --markdown` from the registry; do not edit.", ""]
    for t in types:
        d = t.describe()
        lines += [f"## `{t.name}`", "", f"*{t.category}*, keying `{d['keying']}`. {t.doc}", ""]
        if d["inputs"]:
            lines.append("Inputs: " + ", ".join(
                f"`{i['name']}` ({i['type']}{', optional' if i['optional'] else ''})"
                for i in d["inputs"]))
            lines.append("")
        if d["outputs"]:
            lines.append("Outputs: " + ", ".join(f"`{o['name']}` ({o['type']})"
                                                 for o in d["outputs"]))
            lines.append("")
        if d["params"]:
            lines += ["| param | type | default | doc |", "|---|---|---|---|"]
            for p in d["params"]:
                rng = ""
                if "min" in p or "max" in p:
                    rng = f" [{p.get('min', '')}..{p.get('max', '')}]"
                if "choices" in p:
                    rng = " (" + " / ".join(p["choices"]) + ")"
                default = json.dumps(p["default"], default=str)
                if len(default) > 40:
                    default = default[:37] + "..."
                doc = str(p["doc"]).replace("|", "\\|")
                lines.append(f"| `{p['name']}` | {p['type']}{rng} | `{default}` | {doc} |")
            lines.append("")
    return "\n".join(lines)


def cmd_edit(args: argparse.Namespace) -> int:
    try:
        from .editor import app
    except ImportError as exc:
        print(f"error: the editor is not available ({exc})", file=sys.stderr)
        return 2
    return int(app.main(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
