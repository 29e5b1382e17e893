"""Wait for a quiet machine before taking a timing figure, and record the load around it.

Issue 20 asks every farm figure to be taken with the machine's load below 0.5 and the load
reported. A bench that takes `--quiet-load 0.5` waits (up to `--quiet-timeout` seconds)
until the 1-minute load average is below it, printing what it waits for; if the timeout
passes first it goes on and says so (`quiet_reached: false` in its JSON), so a figure is
never silently taken on a busy machine. Off by default: CI and quick runs never wait.

    python bench/quiet.py 0.5 [--timeout 900]   # exits 0 once quiet, 1 on timeout

The 1-minute average is a decaying mean (time constant one minute): once a job that kept
the load at 2 ends, it takes 60 s x ln(2 / 0.5), about 80 s, to fall below 0.5, so the
wait is a minute or more, not seconds, when another job has just ended.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable

POLL_S = 10.0


def loadavg() -> tuple[float, float, float]:
    return os.getloadavg()


def wait_for_quiet(threshold: float, timeout: float = 900.0, poll: float = POLL_S,
                   load: Callable[[], tuple[float, float, float]] = loadavg,
                   sleep: Callable[[float], None] = time.sleep,
                   clock: Callable[[], float] = time.monotonic,
                   log: Callable[[str], None] = print) -> dict[str, object]:
    """Block until the 1-minute load average is below `threshold` or `timeout` seconds
    have passed; returns what happened, for the bench's JSON: the threshold, whether it
    was reached, the seconds waited, and the load averages (1, 5, 15 min) when the wait
    began and when it ended."""
    t0 = clock()
    first = load()
    now = first
    said = False
    while now[0] >= threshold and clock() - t0 < timeout:
        if not said:
            log(f"quiet: waiting for the 1-minute load average ({now[0]:.2f}) to fall below "
                f"{threshold:g} (at most {timeout:.0f} s)")
            said = True
        sleep(min(poll, max(0.0, timeout - (clock() - t0))))
        now = load()
    reached = now[0] < threshold
    waited = clock() - t0
    if said or not reached:
        log(f"quiet: load {now[0]:.2f} after {waited:.0f} s"
            + ("" if reached else f": still not below {threshold:g}; the figures below are "
               "taken at this load"))
    return {"quiet_threshold": threshold, "quiet_reached": reached, "quiet_waited_s": waited,
            "quiet_load_before_wait": list(first), "quiet_load": list(now)}


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The benches' flags: `--quiet-load X` (off unless given) and `--quiet-timeout S`."""
    ap.add_argument("--quiet-load", type=float, default=None, metavar="LOAD",
                    help="before timing, wait until the 1-minute load average is below LOAD "
                         "(issue 20: 0.5); off by default")
    ap.add_argument("--quiet-timeout", type=float, default=900.0, metavar="S",
                    help="give up waiting after S seconds and go on, saying so (default 900)")


def settle(args: argparse.Namespace, log: Callable[[str], None] = print) -> dict[str, object]:
    """Wait as the flags say (nothing when --quiet-load is not given); the load averages
    now, under `loadavg_start*`, either way."""
    out: dict[str, object] = {}
    if args.quiet_load is not None:
        out.update(wait_for_quiet(args.quiet_load, args.quiet_timeout, log=log))
    one, five, fifteen = loadavg()
    out.update(loadavg_start=one, loadavg_start_5min=five, loadavg_start_15min=fifteen)
    return out


def finish() -> dict[str, float]:
    """The load averages when the bench ends (its own processes included)."""
    one, five, fifteen = loadavg()
    return {"loadavg_end": one, "loadavg_end_5min": five, "loadavg_end_15min": fifteen}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("threshold", type=float)
    ap.add_argument("--timeout", type=float, default=900.0)
    args = ap.parse_args(argv)
    res = wait_for_quiet(args.threshold, args.timeout)
    print(f"load {res['quiet_load'][0]:.2f} (5 min {res['quiet_load'][1]:.2f}, 15 min "
          f"{res['quiet_load'][2]:.2f})")
    return 0 if res["quiet_reached"] else 1


if __name__ == "__main__":
    sys.exit(main())
