"""The Dear PyGui node editor (`rotograph edit`).

Only this package imports dearpygui, and only its GUI modules do (app, node_editor,
inspector, viewers/*_panel). The display-free logic (state, palette, clipboard, specs,
autosave, worker, viewers/data) is importable and tested without a display."""
