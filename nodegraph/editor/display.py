"""Is there an X server to draw on? Probed with Xlib before DPG can abort the process."""

from __future__ import annotations

import ctypes
import ctypes.util
import os


def display_problem() -> str | None:
    """None if an X display can be opened, else a message saying what to do instead."""
    name = os.environ.get("DISPLAY", "")
    if not name:
        return ("no display: DISPLAY is not set. The editor needs an X server; use "
                "`rotograph run GRAPH` for headless work, or run under `xvfb-run`.")
    lib = ctypes.util.find_library("X11")
    if lib is None:
        return "no display: libX11 is not installed (use `rotograph run GRAPH` headless)"
    x11 = ctypes.CDLL(lib)
    x11.XOpenDisplay.restype = ctypes.c_void_p
    x11.XOpenDisplay.argtypes = [ctypes.c_char_p]
    x11.XCloseDisplay.argtypes = [ctypes.c_void_p]
    handle = x11.XOpenDisplay(name.encode())
    if not handle:
        return (f"no display: cannot open X display {name!r}. Use `rotograph run GRAPH` for "
                "headless work, or start an X server (e.g. Xvfb) first.")
    x11.XCloseDisplay(handle)
    return None


def parse_size(text: str) -> tuple[int, int]:
    w, sep, h = str(text).lower().partition("x")
    if not sep or not w.isdigit() or not h.isdigit() or int(w) < 640 or int(h) < 480:
        raise ValueError(f"--size {text!r}: expected WIDTHxHEIGHT of at least 640x480")
    return int(w), int(h)
