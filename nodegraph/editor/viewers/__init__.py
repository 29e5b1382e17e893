"""Viewer panels. `data` and `edits` are display-free; the *_panel modules draw with DPG."""
