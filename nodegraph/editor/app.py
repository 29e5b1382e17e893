"""`rotograph edit`: the viewport, menus, layout, shortcuts and the render loop."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Generator
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import NodeGraphError
from ..graph import Graph
from .display import display_problem, parse_size
from .state import EditorState

Script = Callable[["Editor"], Generator[None, None, None]]
QUICK_EVAL_S = 0.06  # a frame waits this long for an evaluation to finish (then moves on)
ZOOM_FONTS = (5, 6, 7, 8, 9, 10, 11, 12, 14, 16, 18, 21, 24, 28)
GO_TO = "go to "  # the palette's entries for the graph's own nodes


def main(args: argparse.Namespace) -> int:
    why = display_problem()
    if why is not None:
        print(f"error: {why}", file=sys.stderr)
        return 3
    try:
        size = parse_size(args.size)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    state = EditorState(Graph())
    if args.graph is not None:
        if Path(args.graph).exists():
            if not state.open(Path(args.graph)):
                print(f"error: {state.status.text}", file=sys.stderr)
                return 2
        else:  # a new graph to be saved under that name
            state.graph.path = Path(args.graph)
    for msg in state.graph.registry.load_errors:
        state.say(msg, "warning")
    return run(state, size=size, screenshot=args.screenshot, frames=args.frames)


def run(state: EditorState, size: tuple[int, int] = (1600, 900), screenshot: Path | None = None,
        frames: int = 10, script: Script | None = None) -> int:
    """Open the editor on `state`; with a screenshot or a script, exit when done."""
    import dearpygui.dearpygui as dpg

    dpg.create_context()
    try:
        editor = Editor(state, size)
        return editor.loop(screenshot, frames, script)
    finally:
        dpg.destroy_context()


class Editor:
    def __init__(self, state: EditorState, size: tuple[int, int]):
        import dearpygui.dearpygui as dpg

        from .inspector import InspectorPanel
        from .node_editor import NodeEditorPanel

        self.dpg = dpg
        self.state = state
        if not state.viewer_nodes:
            state.default_viewers()
        self.size = size
        self.quit = False
        self.errors: list[str] = []  # viewer failures (scripts and tests check it is empty)
        dpg.configure_app(manual_callback_management=True)
        dpg.create_viewport(title="rotograph", width=size[0], height=size[1], x_pos=0, y_pos=0,
                            disable_close=True)
        dpg.set_exit_callback(self._on_close)
        from .layout import BAR, load_layout

        self.layout = load_layout()
        self._laid_out: Any = None
        self._splitting: str | None = None
        self._framed_graph: Any = None
        sz = self.layout.sizes(*size)
        self.panels: dict[str, Any] = {}  # viewer name -> built panel
        self.tabs: dict[str, int] = {}  # viewer name -> its tab
        self.tab_bars: dict[str, int] = {}
        self.areas: dict[str, int] = {}  # panel area -> its child window
        with dpg.window(tag="main", no_scrollbar=True) as self.window:
            self._menus()
            with dpg.group(horizontal=True) as self.top_row:
                with dpg.child_window(width=sz["nodes"][0], height=max(1, sz["nodes"][1]),
                                      no_scrollbar=True) as ne:
                    self.nodes = NodeEditorPanel(state, ne)
                self.areas["nodes"] = ne
                self.split_nodes = dpg.add_button(label="", width=BAR, height=sz["nodes"][1])
                with dpg.child_window(width=-1, height=max(1, sz["nodes"][1])) as insp:
                    self.inspector = InspectorPanel(state, insp)
                self.areas["inspector"] = insp
            self.split_top = dpg.add_button(label="", width=-1, height=BAR)
            with dpg.group(horizontal=True):
                for side in ("left", "right"):
                    pw, ph = sz[side]
                    with dpg.child_window(width=pw if side == "left" else -1, height=ph,
                                          no_scrollbar=True) as area:
                        with dpg.tab_bar() as bar:
                            self.tab_bars[side] = bar
                            for vt in state.viewers.types():
                                if vt.side == side:
                                    self._build_viewer(vt, pw - 16, ph - 40)
                    self.areas[side] = area
                    if side == "left":
                        self.split_viewers = dpg.add_button(label="", width=BAR, height=ph)
            with dpg.group(horizontal=True):
                dpg.add_button(label="Export", callback=lambda: self.state.export())
                dpg.add_button(label="Maximise", callback=lambda: self.toggle_maximise())
                self.status = dpg.add_text("ready")
        self._palette_window()
        self._dialogs()
        self._font()
        self._fill_theme()
        dpg.set_primary_window(self.window, True)
        dpg.setup_dearpygui()
        dpg.show_viewport()

    def _build_viewer(self, vt: Any, width: int, height: int) -> None:
        """One tab of a registered viewer; a viewer that fails to build is reported only."""
        from .viewers.registry import ViewerContext

        dpg = self.dpg
        with dpg.tab(label=vt.title) as tab:
            try:
                self.panels[vt.name] = vt.make(ViewerContext(self.state, tab, width, height,
                                                             self.panels))
                self.tabs[vt.name] = tab
            except Exception as exc:  # a pack's broken viewer must not take the editor down
                msg = f"viewer {vt.name!r} failed to build: {type(exc).__name__}: {exc}"
                dpg.add_text(msg, wrap=max(200, width), color=(250, 110, 100))
                self.state.say(msg, "error")
                self.errors.append(msg)

    # --- layout: splitters, maximise, remembered per user ----------------------------
    def apply_layout(self, force: bool = False) -> None:
        """Size the panels from the layout fractions and the viewport (on change only)."""
        dpg = self.dpg
        vw, vh = dpg.get_viewport_client_width(), dpg.get_viewport_client_height()
        if vw <= 0 or vh <= 0:
            vw, vh = self.size
        key = (vw, vh, self.layout.top, self.layout.nodes, self.layout.viewers,
               self.layout.maximised)
        if key == self._laid_out and not force:
            return
        self._laid_out = key
        sz = self.layout.sizes(vw, vh)
        top = not self.layout.maximised
        for item in (self.top_row, self.split_top):
            dpg.configure_item(item, show=top)
        if top:
            dpg.configure_item(self.areas["nodes"], width=sz["nodes"][0], height=sz["nodes"][1])
            dpg.configure_item(self.split_nodes, height=sz["nodes"][1])
            dpg.configure_item(self.areas["inspector"], height=sz["nodes"][1])
        dpg.configure_item(self.areas["left"], width=sz["left"][0], height=sz["left"][1])
        dpg.configure_item(self.areas["right"], height=sz["right"][1])
        dpg.configure_item(self.split_viewers, height=sz["left"][1])
        for name, panel in self.panels.items():
            resize = getattr(panel, "resize", None)
            side = self.state.viewers.get(name).side
            if resize is not None:
                resize(sz[side][0] - 16, sz[side][1] - 40)

    def _drag_splitters(self) -> None:
        """A splitter held and dragged moves the panel edge; the layout is saved on release."""
        from .layout import MENU_H, STATUS_H, save_layout

        dpg = self.dpg
        held = next((name for name, item in (("top", self.split_top), ("nodes", self.split_nodes),
                                             ("viewers", self.split_viewers))
                     if dpg.is_item_active(item)), None)
        if held is None:
            if self._splitting is not None:
                self._splitting = None
                save_layout(self.layout)
            return
        self._splitting = held
        mx, my = dpg.get_mouse_pos(local=False)
        vw, vh = dpg.get_viewport_client_width(), dpg.get_viewport_client_height()
        if held == "top":
            self.layout.top = (my - MENU_H) / max(1, vh - MENU_H - STATUS_H)
        elif held == "nodes":
            self.layout.nodes = mx / max(1, vw)
        else:
            self.layout.viewers = mx / max(1, vw)
        self.layout.clamp()
        self.apply_layout()

    def toggle_maximise(self) -> None:
        """The viewers fill the window (again: back to the node editor and inspector)."""
        from .layout import save_layout

        self.layout.maximised = not self.layout.maximised
        self.apply_layout()
        save_layout(self.layout)

    def _zoom_centre(self, factor: float) -> None:
        c0, c1 = self.nodes.canvas_rect()
        self.nodes.zoom_at((c0 + c1) / 2, factor)

    def show(self, viewer: str) -> None:
        """Bring a viewer's tab to the front."""
        vt = self.state.viewers.get(viewer)
        if vt is not None and viewer in self.tabs:
            self.dpg.set_value(self.tab_bars[vt.side], self.tabs[viewer])

    def _fill_theme(self) -> None:
        """No opaque backgrounds drawn over the main window's: Mesa's llvmpipe spends ~80% of
        the editor's CPU filling pixels (perf), and the child windows and the node editor's
        canvas each filled their area again on every frame (~10 ms/frame at 1600x900)."""
        dpg = self.dpg
        with dpg.theme() as fill:
            with dpg.theme_component(dpg.mvAll):
                dpg.add_theme_color(dpg.mvThemeCol_ChildBg, (0, 0, 0, 0))
                dpg.add_theme_color(dpg.mvNodeCol_GridBackground, (0, 0, 0, 0),
                                    category=dpg.mvThemeCat_Nodes)
        dpg.bind_theme(fill)

    def _font(self) -> None:
        """DejaVu Sans Mono (shipped with matplotlib) for the Greek of the docs (λ, β, α)."""
        import importlib.util

        dpg = self.dpg
        spec = importlib.util.find_spec("matplotlib")
        if spec is None or spec.origin is None:
            return
        ttf = Path(spec.origin).parent / "mpl-data" / "fonts" / "ttf" / "DejaVuSansMono.ttf"
        if not ttf.exists():
            return
        with dpg.font_registry():
            font = dpg.add_font(str(ttf), 14)  # DPG 2 loads the glyph ranges it needs
            # the node editor's zoom swaps between sizes (DPG scales no font of one item)
            self.nodes.fonts = {px: dpg.add_font(str(ttf), px) for px in ZOOM_FONTS}
        dpg.bind_font(font)

    # --- menus and dialogs -------------------------------------------------------------------
    def _menus(self) -> None:
        dpg, s = self.dpg, self.state
        with dpg.menu_bar():
            with dpg.menu(label="File"):
                dpg.add_menu_item(label="New", callback=lambda: s.new())
                dpg.add_menu_item(label="Open...", callback=lambda: self._file_dialog("open"))
                self.recent_menu = dpg.add_menu(label="Recent")
                dpg.add_menu_item(label="Save", shortcut="Ctrl+S", callback=self.save)
                dpg.add_menu_item(label="Save as...", callback=lambda: self._file_dialog("save"))
                dpg.add_separator()
                dpg.add_menu_item(label="Quit", callback=self._on_close)
            with dpg.menu(label="Edit"):
                dpg.add_menu_item(label="Undo", shortcut="Ctrl+Z", callback=lambda: s.undo())
                dpg.add_menu_item(label="Redo", shortcut="Ctrl+Shift+Z", callback=lambda: s.redo())
                dpg.add_separator()
                dpg.add_menu_item(label="Copy", shortcut="Ctrl+C", callback=s.copy_selection)
                dpg.add_menu_item(label="Paste", shortcut="Ctrl+V", callback=lambda: s.paste())
                dpg.add_menu_item(label="Duplicate", shortcut="Ctrl+D",
                                  callback=lambda: s.duplicate_selection())
                dpg.add_menu_item(label="Delete", shortcut="Del", callback=s.delete_selection)
                dpg.add_menu_item(label="Select all", shortcut="Ctrl+A", callback=s.select_all)
            with dpg.menu(label="View"):
                dpg.add_menu_item(label="Frame all", shortcut="Home / A", callback=self.frame_all)
                dpg.add_menu_item(label="Frame selected", shortcut="F",
                                  callback=self.frame_selected)
                dpg.add_menu_item(label="Zoom in", shortcut="wheel / =",
                                  callback=lambda: self._zoom_centre(1.25))
                dpg.add_menu_item(label="Zoom out", shortcut="wheel / -",
                                  callback=lambda: self._zoom_centre(0.8))
                dpg.add_menu_item(label="Maximise viewers", shortcut="Ctrl+M",
                                  callback=self.toggle_maximise)
            with dpg.menu(label="Add"):
                dpg.add_menu_item(label="Search...", shortcut="Tab", callback=self.open_palette)
                for cat, names in s.categories().items():
                    with dpg.menu(label=cat):
                        for name in names:
                            dpg.add_menu_item(label=name.split(".", 1)[-1], user_data=name,
                                              callback=lambda snd, a, u: self.add(u))
            with dpg.menu(label="Evaluate"):
                dpg.add_menu_item(label="Evaluate now", callback=lambda: s.evaluate())
                dpg.add_menu_item(label="Export / Render", shortcut="Ctrl+E",
                                  callback=lambda: s.export())
                dpg.add_menu_item(label="Cancel", callback=lambda: s.worker.cancel())
                self.auto_eval = dpg.add_menu_item(label="Auto-evaluate", check=True,
                                                   default_value=s.auto_evaluate,
                                                   callback=self._toggle_auto)
                self.auto_export = dpg.add_menu_item(
                    label="Auto-export (outputs run on every change)", check=True,
                    default_value=s.auto_export,
                    callback=lambda snd, on: setattr(s, "auto_export", bool(on)))
                dpg.add_menu_item(label="Output folder...",
                                  callback=lambda: self._file_dialog("outputs"))
        self._recent_shown: list[Path] = []

    def _toggle_auto(self, sender: Any, on: bool) -> None:
        self.state.auto_evaluate = bool(on)

    def _refresh_recent(self) -> None:
        if self.state.recent == self._recent_shown:
            return
        self._recent_shown = list(self.state.recent)
        self.dpg.delete_item(self.recent_menu, children_only=True)
        for p in self._recent_shown:
            self.dpg.add_menu_item(label=str(p), parent=self.recent_menu, user_data=p,
                                   callback=lambda snd, a, u: self.state.open(u))

    def _dialogs(self) -> None:
        dpg = self.dpg
        with dpg.window(label="Unsaved changes", modal=True, show=False, no_resize=True,
                        width=380, height=110, pos=(self.size[0] // 2 - 190, 200)) as self.ask:
            dpg.add_text("The graph has unsaved changes. Save before closing?")
            with dpg.group(horizontal=True):
                dpg.add_button(label="Save", callback=self._save_and_quit)
                dpg.add_button(label="Discard", callback=self._discard_and_quit)
                dpg.add_button(label="Cancel", callback=lambda: dpg.hide_item(self.ask))
        with dpg.window(label="Recover?", modal=True, show=False, width=460, height=120,
                        pos=(self.size[0] // 2 - 230, 200)) as self.recover_win:
            self.recover_text = dpg.add_text("", wrap=440)
            with dpg.group(horizontal=True):
                dpg.add_button(label="Recover", callback=self._recover)
                dpg.add_button(label="Discard autosave", callback=self._no_recover)
        self._dialog_mode = "open"
        self.file_dialog = dpg.add_file_dialog(directory_selector=False, show=False,
                                               width=700, height=420, callback=self._file_chosen)
        dpg.add_file_extension(".json", parent=self.file_dialog)
        dpg.add_file_extension(".*", parent=self.file_dialog)
        self.folder_dialog = dpg.add_file_dialog(directory_selector=True, show=False,
                                                 width=700, height=420,
                                                 callback=self._file_chosen)

    def _file_dialog(self, mode: str) -> None:
        self._dialog_mode = mode
        self.dpg.show_item(self.folder_dialog if mode == "outputs" else self.file_dialog)

    def _file_chosen(self, sender: Any, app_data: dict[str, Any]) -> None:
        path = app_data.get("file_path_name")
        if not path:
            return
        if self._dialog_mode == "outputs":
            self.state.set_output_folder(Path(path))
        elif self._dialog_mode == "open":
            self.state.open(Path(path))
        else:
            self.state.save(Path(path))

    def save(self) -> None:
        if self.state.graph.path is None:
            self._file_dialog("save")
        else:
            self.state.save()

    def _recover(self) -> None:
        self.state.recover()
        self.dpg.hide_item(self.recover_win)

    def _no_recover(self) -> None:
        self.state.dismiss_recovery()
        self.dpg.hide_item(self.recover_win)

    def _on_close(self) -> None:
        if self.state.needs_save_prompt:
            self.dpg.show_item(self.ask)
        else:
            self.quit = True

    def _save_and_quit(self) -> None:
        self.dpg.hide_item(self.ask)
        if self.state.graph.path is None:
            self._file_dialog("save")
            return
        if self.state.save():
            self.quit = True

    def _discard_and_quit(self) -> None:
        self.quit = True

    # --- palette (Tab) ----------------------------------------------------------------------
    def _palette_window(self) -> None:
        dpg = self.dpg
        with dpg.window(label="Add node", show=False, width=340, height=300, no_collapse=True,
                        pos=(200, 120)) as self.palette:
            self.palette_input = dpg.add_input_text(
                hint="search node types, or a node's name to go to it", width=-1,
                callback=self._palette_search)
            self.palette_list = dpg.add_listbox([], width=-1, num_items=10,
                                                callback=self._palette_pick)
        self._palette_hits: list[str] = []  # type names
        self._palette_nodes: list[str] = []  # node ids ("go to")

    def open_palette(self) -> None:
        dpg = self.dpg
        mx, my = dpg.get_mouse_pos(local=False)
        dpg.configure_item(self.palette, show=True, pos=(int(mx), int(my)))
        dpg.set_value(self.palette_input, "")
        self._palette_search(None, "")
        dpg.focus_item(self.palette_input)

    def _palette_search(self, sender: Any, query: str) -> None:
        hits = self.state.palette(query)
        self._palette_hits = [e.name for e in hits]
        self._palette_nodes = self.state.find_nodes(query)
        g = self.state.graph
        self.dpg.configure_item(self.palette_list, items=[
            *(f"{e.name}   [{e.category}]" for e in hits),
            *(f"{GO_TO}{n}   ({g.nodes[n].type_name})" for n in self._palette_nodes)])

    def _palette_pick(self, sender: Any, label: str) -> None:
        if label.startswith(GO_TO):
            self.go_to(label.removeprefix(GO_TO).split()[0])
        else:
            self.add(label.split()[0])

    def palette_accept(self) -> None:
        """Enter in the palette adds the best match (goes to the best node if no type
        matches)."""
        if self._palette_hits:
            self.add(self._palette_hits[0])
        elif self._palette_nodes:
            self.go_to(self._palette_nodes[0])

    def go_to(self, nid: str) -> None:
        """Select a node and frame it (drawn even if it was far out of view): a view change
        and a selection, no edit."""
        self.dpg.hide_item(self.palette)
        if nid in self.state.graph.nodes:
            self.nodes.select([nid])
            self.nodes.frame([nid])
            self.state.say(f"went to {nid}")

    def add(self, type_name: str) -> None:
        """A new node in free space: right of the selection, else under the pointer, else
        the first free spot (never on top of another node's rectangle)."""
        dpg = self.dpg
        dpg.hide_item(self.palette)
        rects = self.nodes.node_rects()
        sel = [n for n in self.state.selection if n in rects]
        if sel:
            lo, hi = rects[sel[-1]]
            near = (float(hi[0]) + 40.0, float(lo[1]))
        else:
            origin = self.nodes.grid_origin()
            mouse = dpg.get_mouse_pos(local=False)
            if origin is not None and dpg.is_item_hovered(self.nodes.editor):
                doc = self.nodes.to_doc(np.asarray(mouse, float) - origin)
                near = (float(doc[0]), float(doc[1]))
            else:
                near = (40.0, 40.0)
        pos = self.state.free_position(near, {n: (tuple(a), tuple(b))
                                              for n, (a, b) in rects.items()})
        self.state.add_node(type_name, pos)

    def frame_all(self) -> None:
        """Fit the whole graph in the canvas: a view change (no edit, no undo step)."""
        self.nodes.frame()

    def frame_selected(self) -> None:
        """Fit the selected nodes (all when none is selected): a view change."""
        self.nodes.frame([n for n in self.state.selection if n in self.state.graph.nodes]
                         or None)

    # --- keyboard ------------------------------------------------------------------------------
    def typing(self) -> bool:
        dpg = self.dpg
        items = list(self.inspector.widgets.values()) + [self.palette_input]
        items += [c for t in self.inspector.tables.values() for c in t.cells.values()]
        for panel in self.panels.values():
            items += list(getattr(panel, "text_inputs", list)())
        return any(dpg.does_item_exist(i) and dpg.is_item_active(i) for i in items)

    def _keys(self) -> None:
        dpg, s = self.dpg, self.state
        ctrl = dpg.is_key_down(dpg.mvKey_LControl) or dpg.is_key_down(dpg.mvKey_RControl)
        shift = dpg.is_key_down(dpg.mvKey_LShift) or dpg.is_key_down(dpg.mvKey_RShift)
        pressed = dpg.is_key_pressed
        if ctrl and pressed(dpg.mvKey_S):
            self.save()
        if ctrl and pressed(dpg.mvKey_E):
            s.export()
        if ctrl and pressed(dpg.mvKey_M):
            self.toggle_maximise()
        if dpg.is_item_shown(self.palette):
            if pressed(dpg.mvKey_Return):
                self.palette_accept()
            if pressed(dpg.mvKey_Escape):
                dpg.hide_item(self.palette)
            return
        if self.typing():
            return
        if ctrl:
            if pressed(dpg.mvKey_Z):
                s.redo() if shift else s.undo()
            elif pressed(dpg.mvKey_Y):
                s.redo()
            elif pressed(dpg.mvKey_C):
                s.copy_selection()
            elif pressed(dpg.mvKey_V):
                s.paste()
            elif pressed(dpg.mvKey_D):
                s.duplicate_selection()
            elif pressed(dpg.mvKey_A):
                s.select_all()
            return
        if pressed(dpg.mvKey_Tab):
            self.open_palette()
        elif pressed(dpg.mvKey_Delete):
            s.delete_selection()
        elif pressed(dpg.mvKey_F):
            self.frame_selected()
        elif pressed(dpg.mvKey_Home) or pressed(dpg.mvKey_A):
            self.frame_all()
        elif pressed(dpg.mvKey_Plus):
            self._zoom_centre(1.25)
        elif pressed(dpg.mvKey_Minus):
            self._zoom_centre(0.8)
        for panel in self.visible_panels():  # the viewers' own shortcuts
            hook = getattr(panel, "keys_pressed", None)
            if hook is not None:
                hook(ctrl, shift)

    # --- the loop --------------------------------------------------------------------------------
    def frame(self) -> None:
        """One frame: engine bookkeeping, panels, input, then draw."""
        dpg = self.dpg
        self.state.visible_viewers = {n for n, p in self.panels.items()
                                      if p in self.visible_panels()}
        self.state.pump(wait=QUICK_EVAL_S)
        self.apply_layout()
        self._drag_splitters()
        self.nodes.refresh()
        self.inspector.refresh()
        self._update_panels()
        s = self.state
        if (s.pending or s.eval_wanted) and not s.worker.busy:
            # a viewer just made an edit (a handle released): answer in this frame if the
            # evaluation is quick, rather than a frame or two later
            s.pump(wait=QUICK_EVAL_S)
            self._update_panels()
        self._status()
        self._refresh_recent()
        if self.state.recovery_offer is not None and not dpg.is_item_shown(self.recover_win):
            dpg.set_value(self.recover_text, f"An autosave newer than the graph was found "
                          f"({self.state.recovery_offer}). Recover its unsaved edits?")
            dpg.show_item(self.recover_win)
        dpg.render_dearpygui_frame()
        self.nodes.after_render()
        dpg.run_callbacks(dpg.get_callback_queue())
        if self._framed_graph is not self.state.graph and self.nodes.frame():
            self._framed_graph = self.state.graph  # a graph opens seen whole (a view change)
        self.nodes.poll()
        self._keys()

    def _update_panels(self) -> None:
        for panel in self.visible_panels():
            try:
                panel.update()
            except Exception as exc:  # a viewer meeting an odd value must not end the session
                self._viewer_failed(panel, exc)

    def _viewer_failed(self, panel: Any, exc: Exception) -> None:
        import traceback

        name = type(panel).__name__
        msg = f"{name}: {type(exc).__name__}: {exc}"
        if self.state.status.text != msg:
            self.state.say(msg, "error")
            traceback.print_exc(file=sys.stderr)
        self.errors.append(msg)

    def visible_panels(self) -> list[Any]:
        """Only the panels on the shown tabs are updated and redrawn."""
        dpg = self.dpg
        front = {dpg.get_value(bar) for bar in self.tab_bars.values()}
        return [self.panels[n] for n, tab in self.tabs.items() if tab in front]

    def _status(self) -> None:
        from . import theme

        s = self.state
        busy = s.worker.busy
        text = s.status.text
        if busy:
            text = f"evaluating {s.worker.progress.running}...   " + text
        name = s.graph.path.name if s.graph.path else "untitled"
        title = f"rotograph - {name}{' *' if s.graph.modified else ''}"
        self.dpg.set_viewport_title(title)
        folder = s.output_folder()
        outs = "exports: save the graph first" if folder is None else (
            f"exports -> {folder}" + (" (auto)" if s.auto_export else ""))
        drawn = self.nodes.drawing_note()
        self.dpg.set_value(self.status, f"{name}{' (modified)' if s.graph.modified else ''}  |  "
                                        f"frame {s.frame}  |  {outs}  |  "
                                        + (f"{drawn}  |  " if drawn else "") + text)
        self.dpg.configure_item(self.status, color=theme.LEVEL.get(s.status.level))

    def settle(self, frames: int = 2, timeout: float = 60.0) -> None:
        """Finish edits and evaluation, then draw `frames` frames (scripts and shots)."""
        deadline = time.monotonic() + timeout
        s = self.state
        while time.monotonic() < deadline:
            self.frame()  # first: a frame may itself make an edit (a handle released)
            if not (s.worker.busy or s.pending or s.eval_wanted):
                break
            time.sleep(0.005)
        for _ in range(frames):
            self.frame()

    def screenshot(self, path: Path) -> Path:
        """The viewport as a PNG (written after the next frame; see the DPG notes)."""
        dpg = self.dpg
        self.park_pointer()
        self.settle(2)
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.exists():
            path.unlink()
        dpg.output_frame_buffer(file=str(path))
        for _ in range(3):
            self.frame()
        return path

    def park_pointer(self) -> None:
        """Hover highlights leak into shots: move the pointer to a neutral place if we can."""
        import shutil
        import subprocess

        if shutil.which("xdotool"):
            subprocess.run(["xdotool", "mousemove", str(self.size[0] - 5), "2"],
                           capture_output=True, check=False)

    def loop(self, screenshot: Path | None, frames: int, script: Script | None) -> int:
        dpg = self.dpg
        steps = script(self) if script is not None else None
        if screenshot is not None or steps is not None:
            self.settle(2)
        n = 0
        while dpg.is_dearpygui_running() and not self.quit:
            if steps is not None:
                try:
                    next(steps)
                except StopIteration:
                    steps = None
                    if screenshot is None:
                        break
                self.frame()
                continue
            if screenshot is not None:
                self.settle(max(0, frames))
                out = self.screenshot(screenshot)
                if not out.exists():
                    print(f"error: the screenshot {out} was not written", file=sys.stderr)
                    return 1
                print(f"wrote {out}")
                if self.errors:
                    print(f"error: a viewer failed: {self.errors[0]}", file=sys.stderr)
                    return 1
                break
            self.frame()
            n += 1
        self.state.close()
        return 0


def open_graph(path: Path) -> EditorState:
    from ..document import load_graph

    try:  # a bad link or value is dropped / marked on its node, to be fixed in the editor
        st = EditorState(load_graph(Path(path), repair=True))
    except NodeGraphError as exc:
        raise SystemExit(f"error: {exc}") from None
    st.say_load_problems(path)
    return st
