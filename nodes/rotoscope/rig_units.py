"""How `unit = auto` reads a calibration whose file does not say its length unit (TOML,
EasyMocap, multical, JARVIS, OpenCV stereo: the board's unit, metres, centimetres or
millimetres as whoever calibrated chose).

Every length in such a file scales with its unit, so no distance alone tells a rig of
cameras 6.7 m apart in centimetres (669 units) from one 0.67 m apart in millimetres: the
old rule (millimetres past 100 units apart) read every centimetre rig as millimetres.
What does not scale is the picture: the cameras' focal lengths are in pixels. Where the
cameras' optical axes meet (where the actor stands, for a rig round the actor), a person
of PERSON_M fills f * PERSON_M / (depth * height) of each picture; read in the right unit
that share is a capture's (the Pose2Sim demo's phones: 0.41-0.46), read 10 or 100 times
too small or large it is 4 % or 4 times the picture. So the unit is the one whose share
lies nearest FRAMING (a factor of 10 either way covers a person from a wide shot to one
filling the frame). A rig whose axes meet nowhere in its pictures (a stereo pair looking
in parallel) falls back to its spread: the unit that makes it nearest a typical rig's
(`UnitRule.typical`: for a stage up to 50 units apart is metres, 50-1581 centimetres,
past that millimetres). The reason is said in `import.unit_read`, and
`rotoscope.camera_rig` warns whenever auto read another unit than metres, or could not
tell two apart. Its limit: a millimetre rig filming much closer than a capture does (an
upper body at twice the picture, a hand) makes the pictures of a centimetre rig filming a
whole actor from ten times as far, and is read so (warned, with both framings).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from nodes.anim.camera import Camera
from nodes.anim.units import METRIC

PERSON_M = 1.7  # the actor the framing is judged by
FRAMING = 0.35  # share of the picture's height such an actor fills in a capture
MEET_ANGLE_DEG = 5.0  # optical axes this far apart (at least two) meet at one place
# log10 distances from the typical: a reading further than SURE from it (outside 0.18-0.7
# of the picture) leaves a doubt, named when the next unit's lies within PLAUSIBLE (10x)
SURE, PLAUSIBLE = 0.3, 1.0
NAMES = {"m": "metres", "cm": "centimetres", "mm": "millimetres"}


class UnitRule(NamedTuple):
    """What `unit` auto takes a rig for where its views meet nowhere: `what` spread about
    `typical` metres apart, in one of `units`."""

    typical: float
    what: str
    units: tuple[str, ...] = tuple(METRIC)


# a stage round an actor: up to 50 units apart is metres, 50-1581 centimetres, past that
# millimetres; a stereo pair's baseline: metres up to 20 units, past that millimetres (a
# pair 20 m apart films no one actor, one 20 mm apart sees no depth at a few metres; a
# parallel pair in centimetres cannot be told from one in millimetres: said)
STAGE = UnitRule(5.0, "stage")
STEREO = UnitRule(20.0 / np.sqrt(1000.0), "stereo pair", ("m", "mm"))


class UnitGuess(NamedTuple):
    unit: str  # a key of METRIC
    how: str  # why, as `import.unit_read` says it ("auto: ...")
    doubt: str | None  # the unit that fits nearly as well, if any


def camera_spread(cams: Sequence[Camera]) -> float:
    """The largest distance between two cameras' centres (file units)."""
    c = np.array([cam.center for cam in cams])
    return float(np.max(np.linalg.norm(c[:, None] - c[None], axis=-1))) if len(c) else 0.0


def _sees(c: Camera, point: np.ndarray) -> bool:
    """Whether `point` is in front of the camera and inside its picture (with half a
    picture's margin)."""
    x = c.R @ point + c.t
    if not np.isfinite(x).all() or x[2] <= 0:
        return False
    u, v = (c.K @ (x / x[2]))[:2]
    w, h = c.size
    return bool(-0.5 * w <= u <= 1.5 * w and -0.5 * h <= v <= 1.5 * h)


def where_views_meet(cams: Sequence[Camera]) -> tuple[np.ndarray, list[Camera]] | None:
    """The point nearest every camera's optical axis (least squares) and the cameras that
    see it, when the axes do meet there: at least two of them MEET_ANGLE_DEG apart, and
    the point in front of and inside the picture of at least two cameras and half of them
    (a camera of the rig aimed elsewhere does not decide); else None."""
    axes = np.array([c.R[2] for c in cams])
    if len(cams) < 2 or np.min(axes @ axes.T) > np.cos(np.radians(MEET_ANGLE_DEG)):
        return None
    A = np.zeros((3, 3))
    b = np.zeros(3)
    for c, d in zip(cams, axes, strict=True):
        P = np.eye(3) - np.outer(d, d)
        A += P
        b += P @ c.center
    try:
        point = np.linalg.solve(A, b)
    except np.linalg.LinAlgError:
        return None
    seeing = [c for c in cams if _sees(c, point)]
    return (point, seeing) if len(seeing) >= max(2, (len(cams) + 1) // 2) else None


def framing_per_unit(cams: Sequence[Camera], point: np.ndarray) -> float:
    """The share of the picture's height a person PERSON_M file units tall fills at
    `point` (median over the cameras): divided by metres per unit, that person's share."""
    shares = [c.K[1, 1] * PERSON_M / (float((c.R @ point + c.t)[2]) * c.size[1])
              for c in cams]
    return float(np.median(shares))


def _best(fits: dict[str, float], sure: float = SURE, plausible: float = PLAUSIBLE
          ) -> tuple[str, str | None]:
    """The unit whose reading fits best (log10 distance from the typical), and the next
    one when the best is no sure fit and the next a plausible one."""
    order = sorted(fits, key=fits.__getitem__)
    doubt = fits[order[0]] > sure and fits[order[1]] < plausible
    return order[0], order[1] if doubt else None


def _percent(share: float) -> str:
    return f"{float(f'{100 * share:.2g}'):g} %" if share < 10 else f"{share:.3g} times"


def unit_warning(file: str, imported: Mapping[str, Any]) -> str | None:
    """What `rotoscope.camera_rig` says of the unit an imported rig's `unit` auto read
    (`import.units`, `unit_read`, `unit_doubt`): a unit other than metres, or one another
    fits nearly as well; None for metres, a unit given, or one the file states."""
    how = str(imported.get("unit_read", ""))
    if not how.startswith("auto: "):
        return None
    unit, doubt = str(imported.get("units", "m")).split()[0], imported.get("unit_doubt")
    if unit == "m" and doubt is None:
        return None
    why = how.removeprefix("auto: ")
    if doubt is not None:
        return (f"{file}: lengths read as {NAMES[unit]}, but they may be {NAMES[doubt]} "
                f"({why}): set the camera_rig's `unit` to the calibration's")
    return f"{file}: lengths read as {NAMES[unit]} ({why}); set the camera_rig's `unit` if not"


def guess_unit(cams: Sequence[Camera], rule: UnitRule) -> UnitGuess:
    """The length unit of a file that does not say it (see the module doc)."""
    met = where_views_meet(cams)
    if met is not None:
        share = framing_per_unit(met[1], met[0])
        fits = {u: abs(np.log10(share / k / FRAMING)) for u, k in METRIC.items()}
        unit, doubt = _best(fits)
        others = ", ".join(f"in {u} {_percent(share / k)}" for u, k in METRIC.items()
                           if u != unit)
        how = (f"auto: read in {unit}, a {PERSON_M:g} m actor where the cameras' views meet "
               f"fills {_percent(share / METRIC[unit])} of the picture's height, as in a "
               f"capture ({others})")
        return UnitGuess(unit, how, doubt)
    spread = camera_spread(cams)
    if not spread > 0:  # cameras in one place: no length to read (check_rig refuses them)
        return UnitGuess("m", "auto: the cameras stand in one place", None)
    fits = {u: abs(np.log10(spread * METRIC[u] / rule.typical)) for u in rule.units}
    unit, doubt = _best(fits, -np.inf, np.inf)  # rigs of every size: a spread never tells
    how = (f"auto: the cameras' views meet nowhere in their pictures, and they stand up to "
           f"{spread:.4g} units apart: {spread * METRIC[unit]:.3g} m as {unit}, where a "
           f"{rule.what} is about {rule.typical:.2g} m across")
    return UnitGuess(unit, how, doubt)
