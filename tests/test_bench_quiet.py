"""bench/quiet.py: a bench waits for a quiet machine only when asked, and says what it
waited for and the load it got."""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("bench_quiet", ROOT / "bench" / "quiet.py")
quiet = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(quiet)


class FakeMachine:
    """A load average that falls by `step` a poll, and a clock the sleeps move."""

    def __init__(self, load: float, step: float) -> None:
        self.load, self.step, self.t = load, step, 0.0
        self.sleeps: list[float] = []

    def loadavg(self) -> tuple[float, float, float]:
        return (self.load, self.load, self.load)

    def sleep(self, s: float) -> None:
        self.sleeps.append(s)
        self.t += s
        self.load = max(0.0, self.load - self.step)

    def clock(self) -> float:
        return self.t


def _wait(m: FakeMachine, threshold: float, timeout: float, lines: list[str]) -> dict:
    return quiet.wait_for_quiet(threshold, timeout, poll=10.0, load=m.loadavg, sleep=m.sleep,
                                clock=m.clock, log=lines.append)


def test_waits_until_the_load_is_below_the_threshold():
    m, lines = FakeMachine(2.0, 0.5), []
    res = _wait(m, 0.5, 900.0, lines)
    assert res["quiet_reached"] and res["quiet_load"][0] < 0.5
    assert m.sleeps == [10.0, 10.0, 10.0, 10.0] and res["quiet_waited_s"] == 40.0
    assert res["quiet_load_before_wait"][0] == 2.0
    assert "below 0.5" in lines[0] and "2.00" in lines[0] and len(lines) == 2


def test_a_quiet_machine_is_not_waited_for_and_says_nothing():
    m, lines = FakeMachine(0.2, 0.0), []
    res = _wait(m, 0.5, 900.0, lines)
    assert res["quiet_reached"] and m.sleeps == [] and lines == []


def test_gives_up_at_the_timeout_and_says_so():
    m, lines = FakeMachine(3.0, 0.01), []
    res = _wait(m, 0.5, 25.0, lines)
    assert not res["quiet_reached"] and res["quiet_waited_s"] == 25.0
    assert m.sleeps == [10.0, 10.0, 5.0]  # never sleeps past the timeout
    assert "still not below 0.5" in lines[-1]


def test_off_unless_asked(monkeypatch):
    ap = argparse.ArgumentParser()
    quiet.add_arguments(ap)
    monkeypatch.setattr(quiet, "wait_for_quiet", lambda *a, **k: 1 / 0)  # must not be called
    res = quiet.settle(ap.parse_args([]))
    assert set(res) == {"loadavg_start", "loadavg_start_5min", "loadavg_start_15min"}
    args = ap.parse_args(["--quiet-load", "0.5", "--quiet-timeout", "60"])
    assert (args.quiet_load, args.quiet_timeout) == (0.5, 60.0)
    assert set(quiet.finish()) == {"loadavg_end", "loadavg_end_5min", "loadavg_end_15min"}
