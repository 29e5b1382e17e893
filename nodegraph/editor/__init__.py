"""The Dear PyGui node editor (`rotograph edit`).

Of the engine, only this package imports dearpygui, and only its GUI modules do (app,
node_editor, inspector, viewers/generic_panels); node packs' viewer panels may too. The
display-free logic (state, palette, clipboard, specs, autosave, worker, the viewer
registry and edits) is importable and tested without a display. Viewers are found by
port type in the viewer registry (viewers/registry.py, entry-point group
`rotograph.viewers`); the editor itself knows only the generic ones."""
