"""Display-free editor state: selection, clipboard, link requests, edits, files, status.

Every change goes through the engine (Graph methods and commands), so undo, dirty
propagation and saving stay the engine's. Edits made while the background evaluation
runs are queued, the evaluation is cancelled, and they are applied once it has stopped
(the Graph is not thread-safe); the GUI calls `pump()` once per frame."""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import commands as cmd
from ..document import load_graph, load_notes, loaded_problems
from ..errors import NodeGraphError
from ..graph import Graph
from ..params import coerce
from . import autosave, clipboard, palette, recent
from .recent import cache_dir
from .viewers.registry import ViewerRegistry, default_viewers
from .worker import EvalWorker

Edit = Callable[[Graph], None]
NEW_NODE_SIZE = (230.0, 150.0)  # room kept for a node not drawn yet
DEFAULT_NODE_SIZE = (200.0, 130.0)  # a drawn node's usual size, when it is not measured


@dataclass
class Status:
    text: str = "ready"
    level: str = "info"  # info | warning | error
    at: float = 0.0


@dataclass(frozen=True)
class NodeView:
    """What the node editor draws for one node."""

    status: str  # cached | dirty | idle | evaluating | error | bypassed | muted | placeholder
    progress: float | None  # 0..1 while evaluating with progress reports
    seconds: float  # last evaluation time
    error: str  # failure message ('' if none)
    warnings: tuple[str, ...]


class EditorState:
    def __init__(self, graph: Graph | None = None, *, background: bool = True,
                 auto_evaluate: bool = True, viewers: ViewerRegistry | None = None):
        self.graph = graph if graph is not None else Graph()
        self.viewers = viewers if viewers is not None else default_viewers()
        self.background = background
        self.auto_evaluate = auto_evaluate
        # Output nodes (exports, previews, plots: nodes that write files) idle while editing
        # and run on export(); with auto_export they run on every change.
        self.auto_export = False
        self.export_dir: Path | None = None  # None: out/<graph name>/ beside the graph file
        self.exported_version = -1  # graph version of the last export
        self.exporting = False  # the running evaluation is an export
        self._scratch: Path | None = None
        # After an edit the shown viewers' nodes evaluate first (the answer in a frame),
        # then the rest of the graph (its badges); output nodes wait for Export.
        self.visible_viewers: set[str] | None = None  # set by the editor each frame
        self._rest_pending = False
        self.first_result: Any = None  # the fast evaluation after the last edit
        self.selection: list[str] = []
        self.clipboard: dict[str, Any] | None = None
        self.status = Status()
        self.pending: deque[tuple[str, Edit]] = deque()
        self.worker = EvalWorker(self.graph)
        self.autosaver = autosave.Autosaver()
        self.viewer_nodes: dict[str, str] = {}  # viewer kind -> node it follows
        self.frame = 0  # the scrubber's frame, shared by the viewers
        self.recovery_offer: Path | None = None
        self.eval_wanted = True
        self.results_seen = 0
        self.last_eval_result: Any = None
        self.recent: list[Path] = recent.load_recent()
        self._writers: tuple[Any, int, dict[str, None]] = (None, -1, {})  # per version

    # --- status ------------------------------------------------------------
    def say(self, text: str, level: str = "info") -> None:
        self.status = Status(text, level, time.monotonic())

    # --- applying edits --------------------------------------------------------
    def submit(self, label: str, edit: Edit) -> bool:
        """Apply an edit now, or queue it behind the running evaluation (cancelling it)."""
        if self.worker.busy:
            self.pending.append((label, edit))
            self.worker.cancel()
            return True
        return self._apply(label, edit)

    def _apply(self, label: str, edit: Edit) -> bool:
        try:
            edit(self.graph)
        except (NodeGraphError, ValueError, KeyError) as exc:
            self.say(f"{label}: {exc}", "error")
            return False
        self.selection = [n for n in self.selection if n in self.graph.nodes]
        self.viewer_nodes = {k: n for k, n in self.viewer_nodes.items() if n in self.graph.nodes}
        self.eval_wanted = True
        self._rest_pending = False
        return True

    def pump(self, wait: float = 0.0) -> None:
        """Once per frame: apply queued edits, collect results, start evaluation, autosave.
        With `wait`, give a started evaluation that long to finish and collect it, so a
        quick edit is shown in the frame that made it."""
        if self.worker.busy:
            return
        self._collect()
        while self.pending:
            self._apply(*self.pending.popleft())
        if self.eval_wanted and self.auto_evaluate:
            self.evaluate()
            if wait > 0 and self.background and self.worker.wait(timeout=wait):
                self._collect()
        self.autosaver.tick(self.graph)

    # --- evaluation: viewers live, output nodes on export ---------------------------
    def writers(self) -> list[str]:
        """Nodes that write files with their current params (exports, previews, plots)."""
        return list(self._writer_set())

    def _writer_set(self) -> dict[str, None]:
        """The writers, found once per graph version (node_view asks for every drawn node)."""
        g = self.graph
        if self._writers[0] is not g or self._writers[1] != g.version:
            self._writers = (g, g.version, dict.fromkeys(
                n for n, x in g.nodes.items()
                if x.type is not None and x.type.can_write and x.type.writes(x.params)))
        return self._writers[2]

    def output_folder(self) -> Path | None:
        """Where exports go: the folder chosen, else out/<graph name>/ beside the graph file
        (None for a graph never saved: it has no folder yet)."""
        if self.export_dir is not None:
            return Path(self.export_dir)
        path = self.graph.path
        if path is None:
            return None
        name = Path(path).name.removesuffix(".json").removesuffix(".graph")
        return Path(path).resolve().parent / "out" / name

    def scratch_folder(self) -> Path:
        """Where a writer that feeds the viewers (a diagnostic plot, a saved fit) writes
        while outputs idle: a folder of this session in the user's cache (removed on
        close), never the current or the graph's folder."""
        if self._scratch is None:
            import tempfile

            root = cache_dir() / "scratch"
            root.mkdir(parents=True, exist_ok=True)
            name = Path(self.graph.path).name if self.graph.path else "untitled"
            self._scratch = Path(tempfile.mkdtemp(prefix=f"{name}-", dir=root))
        return self._scratch

    def set_output_folder(self, path: Path | None) -> None:
        self.export_dir = Path(path).expanduser().resolve() if path else None
        self.say(f"exports go to {self.output_folder()}")

    def evaluate(self, wait: bool = False, export: bool | None = None) -> None:
        """Evaluate what the viewers show; with `export` (default: auto-export) the output
        nodes too, into the output folder."""
        self.eval_wanted = False
        export = self.auto_export if export is None else export
        targets: tuple[str, ...] = ()
        if export:
            folder = self.output_folder()
            if folder is None:
                self.say("export: save the graph first (its output folder is beside it)",
                         "warning")
                export = False
            else:
                self.graph.out_dir = folder
                self.exporting = True
        if not export:
            self.exporting = False
            writers = set(self.writers())
            rest = tuple(n for n in self.graph.topological() if n not in writers)
            shown = tuple(dict.fromkeys(
                n for k, n in self.viewer_nodes.items()
                if (self.visible_viewers is None or k in self.visible_viewers)
                and n in self.graph.nodes and n not in writers))
            if shown and not self._rest_pending and set(shown) != set(rest):
                targets, self._rest_pending = shown, True  # first what is on screen
            else:
                targets, self._rest_pending = rest, False
            if not targets:
                return
            self.graph.out_dir = self.scratch_folder()
        if self.background:
            self.worker.start(targets)
            if wait:
                self.worker.wait()
                self._collect()
        else:
            self.worker.run(None, targets)  # the same bookkeeping, on this thread
            self._collect()

    def export(self, wait: bool = False) -> None:
        """Run the output nodes (Export / Render) into the output folder."""
        if self.worker.busy:
            self.worker.cancel()
            self.worker.wait()
            self._collect()
        self.evaluate(wait=wait, export=True)

    def wait_idle(self, timeout: float = 60.0) -> None:
        """Finish queued edits and evaluation (scripts, tests and screenshots)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.worker.wait(timeout=0.05)
            self.pump()
            if not self.worker.busy and not self.pending and not self.eval_wanted:
                return

    def _collect(self) -> None:
        if self.worker.results == self.results_seen:
            return
        self.results_seen = self.worker.results
        r = self.worker.last
        self.last_eval_result = r
        if r is None:
            return
        if r.cancelled:
            self.eval_wanted = True  # the edit that cancelled it needs a fresh evaluation
            return
        if self._rest_pending:
            self.first_result = r
            self.eval_wanted = True  # then the rest of the graph
        if r.error:
            self.say(f"evaluation failed: {r.error}", "error")
            return
        failed = self.graph.own_failures
        ran = ", ".join(r.evaluated) if r.evaluated else "nothing (all cached)"
        msg = f"evaluated {ran} in {r.seconds:.2f} s"
        if self.exporting:
            self.exported_version = self.graph.version
            msg = f"exported to {self.output_folder()}: " + msg
        if failed:
            self.say(msg + f"; {len(failed)} failed: {failed[0]}", "error")
        else:
            self.say(msg)
        self.autosaver.after_evaluation(self.graph)  # autosave on evaluation, too

    # --- what the node editor shows ----------------------------------------------
    def node_view(self, nid: str) -> NodeView:
        g = self.graph
        status = g.status(nid)
        prog = None
        if self.worker.busy and self.worker.progress.running == nid:
            status = "evaluating"
            done, total, _ = self.worker.progress.node.get(nid, (0, 0, ""))
            prog = done / total if total else None
        st = g.node_state(nid)
        err = st.failure.message if st.failure is not None else ""
        if status == "dirty" and not self.auto_export and nid in self._writer_set():
            status = "idle"  # an output node waiting for Export
        # what the file holds that the node cannot use (a typo'd param, a bad value, a link
        # dropped on opening): said on the node and in the inspector
        extra = [n for n in load_notes(g, nid) if n not in err]  # (a bad value is the error)
        return NodeView(status, prog, st.last_seconds, err, tuple(st.warnings) + tuple(extra))

    def viewers_for(self, nid: str, following: bool = True) -> list[str]:
        """The viewers that can show this node's outputs (by their port types)."""
        nt = self.graph.node(nid).type
        if nt is None:
            return []
        names = self.viewers.for_ports(o.type for o in nt.outputs)
        return [v for v in names if not following or self.viewers.get(v).follows]

    def default_viewers(self) -> None:
        """On opening a graph: each viewer follows the most downstream node it can show, or
        the first node it prefers (e.g. the one whose params it edits), so a template opens
        ready to work in."""
        order = self.graph.topological()
        for vt in self.viewers.types():
            if not vt.follows or vt.name in self.viewer_nodes:
                continue
            able = [n for n in order if vt.name in self.viewers_for(n)]
            own = [n for n in able if vt.prefer is not None and self.graph.nodes[n].type
                   is not None and vt.prefer(self.graph.nodes[n].type)]
            able = own[:1] or able
            if able:
                self.viewer_nodes[vt.name] = able[-1]

    def follow_selection(self) -> None:
        """Each viewer follows the last selected node it can show."""
        for nid in self.selection:
            for kind in self.viewers_for(nid):
                self.viewer_nodes[kind] = nid

    # --- palette and node edits ------------------------------------------------------
    def palette(self, query: str) -> list[palette.PaletteEntry]:
        reg = self.graph.registry
        return palette.search(reg.types(), query, order=tuple(reg.categories()))

    def find_nodes(self, query: str, limit: int = 10) -> list[str]:
        """Nodes of the graph by id (the palette's "go to")."""
        return palette.find_nodes({n: x.type_name for n, x in self.graph.nodes.items()},
                                  query, limit)

    def categories(self) -> dict[str, list[str]]:
        reg = self.graph.registry
        return palette.by_category(reg.types(), tuple(reg.categories()))

    def add_node(self, type_name: str, pos: tuple[float, float] = (0.0, 0.0)) -> str | None:
        try:
            node = self.graph.make_node(type_name, self._unqueued_id(type_name), pos=pos)
        except NodeGraphError as exc:
            self.say(str(exc), "error")
            return None
        edit = _AddEdit(node)
        self.submit("add node", edit)
        self.selection = [node.id]
        self.say(f"added {node.id} ({type_name})")
        return node.id

    def _unqueued_id(self, type_name: str) -> str:
        """A fresh id that no queued (not yet applied) AddNode has taken either."""
        queued = {getattr(e, "node_id", None) for _, e in self.pending}
        base = self.graph.new_id(type_name)
        nid, n = base, 2
        while nid in queued or nid in self.graph.nodes:
            nid, n = f"{base.rstrip('0123456789')}{n}", n + 1
        return nid

    def request_link(self, src: str, dst: str) -> str | None:
        """Link src -> dst if the engine allows it; else the refusal, also put in the status."""
        why = self.graph.check_connect(src, dst)
        if why is not None:
            self.say(why, "error")
            return why
        self.submit("link", lambda g: g.connect(src, dst))
        self.say(f"linked {src} -> {dst}")
        return None

    def unlink(self, dst: str) -> None:
        self.submit("unlink", lambda g: g.disconnect(dst))
        self.say(f"unlinked {dst}")

    def set_param(self, nid: str, name: str, value: Any, from_text: bool = False) -> None:
        node = self.graph.nodes.get(nid)
        if node is not None and not from_text and node.params.get(name) == value \
                and name not in node.extra.get("bad_params", {}):  # (setting one fixes it)
            return  # no command for an unchanged value (keeps the undo history clean)
        self.submit(f"{nid}.{name}", lambda g: g.set_param(nid, name, value, from_text=from_text))

    def drop_unknown_param(self, nid: str, name: str) -> None:
        """Remove a param the file names but the node's type lacks (a typo), undoably."""
        if self.submit("remove unknown parameter", lambda g: g.drop_unknown_param(nid, name)):
            self.say(f"removed the unknown parameter {name!r} from {nid}")

    def use_default(self, nid: str, name: str) -> None:
        """Replace a value the file gave that the param refuses by the param's default."""
        node = self.graph.nodes.get(nid)
        p = node.type.param(name) if node is not None and node.type is not None else None
        if p is not None:
            self.set_param(nid, name, p.default)

    def edit_param(self, nid: str, name: str, edit: cmd.ParamEdit, label: str = "edit") -> bool:
        """A pack's typed edit of one param (e.g. one segment of one key) as one undo step that
        holds the edit and its inverse, not copies of the value."""
        if nid not in self.graph.nodes:
            return False
        return self.submit(label, lambda g: g.execute(cmd.EditParam(nid, name, edit)))

    def set_params(self, nid: str, values: dict[str, Any], label: str = "edit") -> None:
        """Several params of one node as one undoable step (e.g. inline value + clear file)."""
        node = self.graph.nodes.get(nid)
        if node is None or node.type is None:
            return
        try:
            coerced = {k: coerce(node.type.param(k), v) for k, v in values.items()
                       if node.type.param(k) is not None and node.params.get(k) != v}
        except NodeGraphError as exc:
            self.say(f"{nid}: {exc}", "error")
            return
        if coerced:
            self.submit(label, lambda g: g.execute(cmd.Batch(
                [cmd.SetParam(nid, k, v) for k, v in coerced.items()], label=label)))

    def move_node(self, nid: str, pos: tuple[float, float]) -> None:
        node = self.graph.nodes.get(nid)
        if node is not None and tuple(node.pos) != (float(pos[0]), float(pos[1])):
            self.submit("move", lambda g: g.move_node(nid, pos))

    def move_nodes(self, moves: dict[str, tuple[float, float]]) -> None:
        """Nodes dragged together move back together on undo."""
        moves = {n: p for n, p in moves.items() if n in self.graph.nodes}
        if len(moves) == 1:
            self.move_node(*next(iter(moves.items())))
        elif moves:
            self.submit("move", lambda g: g.execute(cmd.Batch(
                [cmd.MoveNode(n, p) for n, p in moves.items()], label="move nodes")))

    def set_flag(self, nid: str, flag: str, on: bool) -> None:
        fn = Graph.set_bypass if flag == "bypass" else Graph.set_mute
        self.submit(flag, lambda g: fn(g, nid, on))

    def delete_selection(self) -> None:
        ids = [n for n in self.selection if n in self.graph.nodes]
        if not ids:
            return
        self.submit("delete", lambda g: g.execute(
            cmd.Batch([cmd.RemoveNode(n) for n in ids], label="delete")))
        self.say(f"deleted {', '.join(ids)}")
        self.selection = []

    def copy_selection(self) -> None:
        ids = [n for n in self.selection if n in self.graph.nodes]
        if ids:
            self.clipboard = clipboard.copy_fragment(self.graph, ids)
            self.say(f"copied {len(ids)} node(s)")

    def paste(self, offset: tuple[float, float] = (40.0, 40.0)) -> list[str]:
        if self.clipboard is None:
            self.say("nothing to paste", "warning")
            return []
        try:
            batch, ids = clipboard.paste_command(self.graph, self.clipboard, offset)
        except (NodeGraphError, ValueError, KeyError) as exc:
            self.say(f"paste: {exc}", "error")
            return []
        self.submit("paste", lambda g: g.execute(batch))
        self.selection = ids
        self.say(f"pasted {', '.join(ids)}")
        return ids

    def duplicate_selection(self) -> list[str]:
        saved = self.clipboard
        self.copy_selection()
        ids = self.paste() if self.clipboard is not saved else []
        self.clipboard = saved
        return ids

    def select_all(self) -> None:
        self.selection = list(self.graph.nodes)

    def free_position(self, near: tuple[float, float] = (40.0, 40.0),
                      rects: dict[str, tuple[tuple[float, float], tuple[float, float]]]
                      | None = None, size: tuple[float, float] = NEW_NODE_SIZE,
                      gap: float = 20.0) -> tuple[float, float]:
        """The first spot from `near` (scanning right, then down) where a node of `size`
        overlaps no node's rectangle (`rects`: id -> (min, max) corners in document units,
        as drawn; a node without one counts as DEFAULT_NODE_SIZE at its position)."""
        w, h = size
        reach = (near[0] + (w + gap) * 12, near[1] + (h + gap) * 60)  # the spots scanned
        boxes = []
        for nid, node in self.graph.nodes.items():
            lo, hi = (rects or {}).get(nid) or (node.pos, (node.pos[0] + DEFAULT_NODE_SIZE[0],
                                                           node.pos[1] + DEFAULT_NODE_SIZE[1]))
            box = (lo[0] - gap, lo[1] - gap, hi[0] + gap, hi[1] + gap)
            if box[2] > near[0] and box[3] > near[1] and box[0] < reach[0] and box[1] < reach[1]:
                boxes.append(box)  # (on a big graph most nodes are nowhere near)
        for row in range(60):
            for col in range(12):
                x, y = near[0] + (w + gap) * col, near[1] + (h + gap) * row
                if all(x + w <= x0 or x >= x1 or y + h <= y0 or y >= y1
                       for x0, y0, x1, y1 in boxes):
                    return (float(x), float(y))
        return (float(near[0]), float(near[1]))

    def frame_all(self) -> tuple[float, float, float, float] | None:
        """Bounds (x0, y0, x1, y1) of every node position, for the view to fit."""
        if not self.graph.nodes:
            return None
        xs = [n.pos[0] for n in self.graph.nodes.values()]
        ys = [n.pos[1] for n in self.graph.nodes.values()]
        return min(xs), min(ys), max(xs), max(ys)

    def undo(self) -> None:
        self.submit("undo", lambda g: self.say("undo" if g.undo() else "nothing to undo"))

    def redo(self) -> None:
        self.submit("redo", lambda g: self.say("redo" if g.redo() else "nothing to redo"))

    # --- files ---------------------------------------------------------------------
    def _replace_graph(self, g: Graph) -> None:
        self.worker.cancel()
        self.worker.wait()
        self.pending.clear()
        self.graph = g
        self.worker = EvalWorker(g)
        self.results_seen = 0
        self.selection, self.viewer_nodes = [], {}
        self.autosaver = autosave.Autosaver()
        self.eval_wanted = True

    def new(self) -> None:
        self._replace_graph(Graph(self.graph.registry))
        self.say("new graph")

    def open(self, path: Path) -> bool:
        try:
            # a bad link or value is dropped / marked on its node, so it can be fixed here
            g = load_graph(Path(path), self.graph.registry, repair=True)
        except NodeGraphError as exc:
            self.say(str(exc), "error")
            return False
        self._replace_graph(g)
        self.default_viewers()
        self.recent = recent.add_recent(path)
        self.recovery_offer = autosave.recovery_for(path)
        self.say(f"opened {path}" + (" (an autosave is newer: recover?)"
                                     if self.recovery_offer else ""))
        self.say_load_problems(path)
        return True

    def say_load_problems(self, path: Path) -> None:
        """On opening: the first thing the file holds that the graph cannot use (a typo'd
        param's default in force, a bad value, a link dropped), and how many more."""
        problems = loaded_problems(self.graph)
        if problems:
            more = f" (+{len(problems) - 1} more, see the nodes)" if len(problems) > 1 else ""
            self.say(f"opened {path}; {problems[0]}{more}", "warning")

    def recover(self) -> bool:
        """Load the newer autosave in place of the graph; it stays unsaved until Ctrl+S."""
        side = self.recovery_offer
        if side is None:
            return False
        path = self.graph.path
        try:
            g = Graph.load(side, self.graph.registry)
        except NodeGraphError as exc:
            self.say(f"recovery failed: {exc}", "error")
            return False
        g.path = path
        if path is not None:
            g.base_dir = Path(path).resolve().parent
        g.version = g.saved_version + 1  # recovered edits are unsaved
        self._replace_graph(g)
        self.recovery_offer = None
        self.say(f"recovered unsaved edits from {side}")
        return True

    def dismiss_recovery(self) -> None:
        autosave.discard(self.graph.path)
        self.recovery_offer = None

    def save(self, path: Path | None = None) -> bool:
        if self.worker.busy:
            self.worker.cancel()
            self.worker.wait()
        path = Path(path) if path is not None else self.graph.path
        if path is None:
            self.say("save as: choose a file first", "warning")
            return False
        old = self.graph.path
        try:
            self.graph.save(path)
        except (NodeGraphError, OSError) as exc:
            self.say(f"save failed: {exc}", "error")
            return False
        autosave.discard(old)
        autosave.discard(path)
        self.recent = recent.add_recent(path)
        self.say(f"saved {path}")
        return True

    def close(self) -> None:
        """A clean close: the side file goes (the caller asked about unsaved edits first)."""
        self.worker.cancel()
        self.worker.wait(timeout=5)
        autosave.discard(self.graph.path)
        if self._scratch is not None:
            import shutil

            shutil.rmtree(self._scratch, ignore_errors=True)
            self._scratch = None

    @property
    def needs_save_prompt(self) -> bool:
        return self.graph.modified


class _AddEdit:
    def __init__(self, node: Any):
        self.node, self.node_id = node, node.id

    def __call__(self, g: Graph) -> None:
        g.execute(cmd.AddNode(self.node))
