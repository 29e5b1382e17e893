"""One clock for views filmed at different frame rates (a 30 fps phone beside 60 fps ones).

Views are paired by time, not by frame number: the clock is the reference view's frame
rate, and a view at another rate is read at the clock's instants, each clock frame taking
the view's frame nearest its time (a 30 fps view beside 60 fps ones shows each of its
frames for two clock frames; a 120 fps one gives every other frame). A view's offset is
then in clock frames too, so the sync, the swap resolution and the suggestions treat every
view alike. Paired frame by frame instead, a 30 fps view's frame 50 (1.67 s) is solved with
the others' frame 50 (0.83 s): a wrong solve that looks fine.

A view whose rate is a guess (a folder of pictures, read at 24 fps) or within 2 % of the
clock's (59.94 beside 60) keeps its own frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from nodes.anim.timing import same_rate


@dataclass(frozen=True)
class ViewClock:
    fps: float  # the clock's frames per second (the reference view's)
    scale: dict[str, float] = field(default_factory=dict)  # view -> its frames per clock
    # frame; absent = 1 (same rate, or a rate that is only a guess)
    rates: dict[str, float] = field(default_factory=dict)  # the views' own rates

    def factor(self, view: str) -> float:
        return self.scale.get(view, 1.0)

    def source(self, view: str, frames: np.ndarray) -> np.ndarray:
        """The view's own frame nearest in time to each clock frame (a half rounds up)."""
        f = np.asarray(frames, int)
        s = self.factor(view)
        return f if s == 1.0 else np.floor(f * s + 0.5 + 1e-9).astype(int)

    def length(self, view: str, n_frames: int) -> int:
        """Clock frames 0.. whose nearest frame of the view is one of its n_frames."""
        s = self.factor(view)
        if s == 1.0 or n_frames <= 0:
            return n_frames
        return max(0, math.ceil((n_frames - 0.5) / s - 1e-9))

    def to_clock(self, view: str, own_frames: float) -> int:
        """A count of the view's own frames (an offset typed by hand) in clock frames."""
        return int(round(own_frames / self.factor(view)))

    def to_own(self, view: str, clock_frames: float) -> int:
        return int(np.floor(clock_frames * self.factor(view) + 0.5 + 1e-9))

    def report(self) -> dict:
        return {"fps": round(self.fps, 3), "resampled": {
            n: {"fps": round(self.rates[n], 3), "frames_per_clock_frame": round(s, 4)}
            for n, s in self.scale.items()}}


def view_clock(rates: dict[str, float], reference: str) -> ViewClock:
    """The clock for views at `rates` (view -> fps; views whose rate is only guessed are
    left out): the reference's rate, else (the reference's rate unknown) the highest."""
    known = {n: float(r) for n, r in rates.items() if r and r > 0}
    if not known:
        return ViewClock(0.0)
    fps = known.get(reference) or max(known.values())
    scale = {n: r / fps for n, r in known.items() if not same_rate(r, fps)}
    return ViewClock(fps, scale, known)
