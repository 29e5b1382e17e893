"""`unit = auto` on calibrations whose files do not say their length unit. It took
millimetres past 100 units apart, metres below: every centimetre rig of a real size
(0.5-20 m: 50-2,000 units) was read as millimetres (ten times too small) or metres (a
hundred times too large), and said so only as "lengths read as millimetres". It now
reads the unit in which an actor where the cameras' views meet fills the share of the
picture a capture's does (`nodes/rotoscope/rig_units.py`): metre, centimetre and
millimetre rigs of 0.5-20 m in every format that does not say its unit, and warns,
naming the unit it took and the param, where two units fit nearly alike."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
from calibration_files import write_easymocap, write_jarvis, write_multical
from test_foreign_calibrations import TOML, _stereo_files, _write_toml, freemocap_toml

from nodes.anim.camera import Camera, look_at
from nodes.anim.rig import CameraRig
from nodes.rotoscope.rig_import import read_rig
from nodes.rotoscope.rig_units import (
    PERSON_M,
    STAGE,
    STEREO,
    camera_spread,
    guess_unit,
    unit_warning,
    where_views_meet,
)

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
SIZE = (1920, 1080)
ACTOR = np.array([0.0, 1.0, 0.0])


def stage(n: int, spread: float, share: float, arc: float = 360.0) -> list[Camera]:
    """`n` cameras at 1.5 m on an arc of `arc` degrees round an actor at the origin,
    `spread` metres between the farthest two, lenses that frame a PERSON_M actor at
    `share` of the picture's height (a phone at 0.4, a wide shot at 0.15)."""
    steps = np.radians(np.linspace(0.0, arc, n, endpoint=arc < 360.0))
    chord = max(np.linalg.norm(np.array([np.sin(a), np.cos(a)]) - [np.sin(b), np.cos(b)])
                for a in steps for b in steps)
    radius = spread / chord
    cams = []
    for i, a in enumerate(steps):
        pos = np.array([radius * np.sin(a), 1.5, radius * np.cos(a)])
        depth = float(np.linalg.norm(pos - ACTOR))
        f = share * depth * SIZE[1] / PERSON_M
        K = np.array([[f, 0, SIZE[0] / 2], [0, f, SIZE[1] / 2], [0, 0, 1.0]])
        cam = look_at(f"cam{i + 1:02d}", pos, ACTOR, K, SIZE)
        cams.append(replace(cam, dist=np.array([-0.05, 0.02, 0.0, 0.0, 0.0])))
    return cams


RIGS = {  # name: the cameras
    "pair 0.5 m, 3 m away": (lambda: stage(2, 0.5, 0.4, arc=9.6)),
    "pair 1 m": (lambda: stage(2, 1.0, 0.4, arc=30.0)),
    "three 2 m, wide shot": (lambda: stage(3, 2.0, 0.15, arc=90.0)),
    "four 5 m": (lambda: stage(4, 5.0, 0.4)),
    "four 10 m, close": (lambda: stage(4, 10.0, 0.8)),
    "six 20 m": (lambda: stage(6, 20.0, 0.3)),
    "eight 20 m, wide shot": (lambda: stage(8, 20.0, 0.13)),
}


def _scaled(cams: list[Camera], k: float) -> list[Camera]:
    """The cameras with their translations in file units of `k` metres."""
    return [replace(c, t=c.t / k) for c in cams]


def _table(c: Camera) -> dict:
    return {"name": c.name, "size": list(c.size), "matrix": c.K.tolist(),
            "distortions": c.dist.tolist(), "rotation": cv2.Rodrigues(c.R)[0].ravel().tolist(),
            "translation": c.t.tolist()}


def write(fmt: str, folder: Path, cams: list[Camera]) -> Path:
    """The cameras (translations already in the file's unit) as `fmt` writes them."""
    if fmt == "pose2sim":
        tables = {c.name: _table(c) for c in cams}
        tables["metadata"] = {"adjusted": False, "error": 0.0}
        return _write_toml(folder / "Calib.toml", tables)
    if fmt == "aniposelib":
        tables = {f"cam_{i}": {**_table(c), "size": [int(v) for v in c.size]}
                  for i, c in enumerate(cams)}
        tables["metadata"] = {"adjusted": True, "error": 0.8}
        return _write_toml(folder / "calibration.toml", tables)
    if fmt == "caliscope":
        tables = {}
        for i, c in enumerate(cams):
            table = {"port": i + 1, "rotation_count": 0, "error": 0.4, "ignore": False,
                     **_table(c)}
            del table["name"]
            tables[f"cameras.{i + 1}"] = table
        return _write_toml(folder / "camera_array.toml", tables)
    if fmt == "easymocap":
        write_easymocap(folder, cams)
        return folder / "intri.yml"
    if fmt == "multical":
        write_multical(folder / "calibration.json", cams)
        return folder / "calibration.json"
    if fmt == "jarvis":  # it writes metres * 1000: hand it the file's units / 1000
        write_jarvis(folder / "jarvis", [replace(c, t=c.t / 1000.0) for c in cams])
        return folder / "jarvis" / f"{cams[0].name}.yaml"
    raise AssertionError(fmt)


FORMATS = ["pose2sim", "aniposelib", "caliscope", "easymocap", "multical", "jarvis"]


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("unit", list(UNITS))
def test_every_format_without_a_unit_reads_real_rigs_in_their_unit(tmp_path, fmt, unit):
    for i, (name, make) in enumerate(RIGS.items()):
        cams = make()
        folder = tmp_path / str(i)
        folder.mkdir()
        rig = read_rig(write(fmt, folder, _scaled(cams, UNITS[unit])), up="y")
        want = "m" if unit == "m" else f"{unit} -> m"
        assert rig.imported["units"] == want, (name, rig.imported)
        assert camera_spread(rig.cameras) == pytest.approx(camera_spread(cams)), name
        warned = unit_warning("calib", rig.imported)
        if unit != "m":  # what was taken is said, with the param
            assert f"read as {dict(cm='centimetres', mm='millimetres')[unit]}" in warned
            assert "camera_rig's `unit`" in warned
        # a unit given is taken as given, and said by no warning
        given = read_rig(write(fmt, folder, _scaled(cams, 0.01)), up="y", unit="cm")
        assert given.imported["unit_read"] == "given" and unit_warning("c", given.imported) is None
        assert camera_spread(given.cameras) == pytest.approx(camera_spread(cams)), name


def test_the_demo_in_each_unit_reads_as_the_demo(tmp_path):
    ref = read_rig(TOML)
    for unit, k in UNITS.items():
        got = read_rig(write("aniposelib", tmp_path, _scaled(list(ref.cameras), k)), up="y")
        assert got.imported["units"].split()[0] == unit
        assert camera_spread(got.cameras) == pytest.approx(camera_spread(ref.cameras))
        assert "unit_doubt" not in got.imported


def test_a_freemocap_file_says_its_millimetres_whatever_the_framing(tmp_path):
    rig = read_rig(freemocap_toml(tmp_path / "calibration.toml", read_rig(TOML)))
    assert rig.imported["units"] == "mm -> m" and unit_warning("c", rig.imported) is None


def test_a_stereo_pair_reads_its_unit_from_where_its_views_meet(tmp_path):
    a, b = stage(2, 1.0, 0.4, arc=30.0)
    for unit, k in UNITS.items():
        folder = tmp_path / unit
        folder.mkdir()
        got = read_rig(_stereo_files(folder, a, b, k))
        assert got.imported["units"].split()[0] == unit
        assert camera_spread(got.cameras) == pytest.approx(1.0)


def test_a_parallel_pair_falls_back_to_its_baseline_and_says_so(tmp_path):
    """Two cameras looking the same way meet nowhere: the baseline alone decides (m up
    to 20 units, mm past), and the warning says what else it could be and the param."""
    K = np.array([[1400.0, 0, 960], [0, 1400.0, 540], [0, 0, 1]])
    a = look_at("a", np.array([0.0, 1.5, 4.0]), np.array([0.0, 1.5, 0.0]), K, SIZE)
    b = look_at("b", np.array([0.12, 1.5, 4.0]), np.array([0.12, 1.5, 0.0]), K, SIZE)
    assert where_views_meet([a, b]) is None
    mm = read_rig(_stereo_files(tmp_path, a, b, 0.001))
    assert mm.imported["units"] == "mm -> m"
    said = unit_warning("stereo.yml", mm.imported)
    assert "read as millimetres, but they may be metres" in said \
        and "meet nowhere" in said and "camera_rig's `unit`" in said
    unit, _, doubt = guess_unit(_scaled([a, b], 0.001), STEREO)
    assert (unit, doubt) == ("mm", "m")
    unit, _, doubt = guess_unit([a, b], STEREO)
    assert unit == "m" and doubt == "mm"
    assert unit_warning("s", {"units": "m", "unit_read": "auto: x", "unit_doubt": "mm"})


def test_a_stage_that_meets_nowhere_reads_by_its_spread():
    """Cameras all looking one way (a row of cameras on one wall, aimed straight out):
    their spread decides, metres up to 50 units, centimetres to 1,581, millimetres past."""
    K = np.array([[1400.0, 0, 960], [0, 1400.0, 540], [0, 0, 1]])
    row = [look_at(f"c{i}", np.array([x, 1.5, 4.0]), np.array([x, 1.5, 0.0]), K, SIZE)
           for i, x in enumerate((0.0, 1.5, 3.0))]
    assert where_views_meet(row) is None
    for unit, k in UNITS.items():
        got, _, doubt = guess_unit(_scaled(row, k), STAGE)
        assert got == unit and doubt is not None


def test_a_close_up_in_millimetres_is_where_the_framing_errs_and_says_so():
    """The rule's limit: a millimetre rig filming an upper body at twice the picture reads
    as centimetres (the same pictures as a full body ten times as far); the warning
    gives both framings, for the user (and triangulate's scale check) to tell."""
    unit, how, _ = guess_unit(_scaled(stage(3, 1.0, 2.0, arc=60.0), 0.001), STAGE)
    assert unit == "cm"
    said = unit_warning("c.toml", {"units": "cm -> m", "unit_read": how})
    assert "fills 20 % of the picture's height" in said and "in mm 200 %" in said


def test_cameras_in_one_place_read_no_unit_without_a_numpy_warning():
    import warnings

    K = np.array([[1400.0, 0, 960], [0, 1400.0, 540], [0, 0, 1]])
    one = [look_at(f"c{i}", np.array([0.0, 1.5, 4.0]), ACTOR, K, SIZE) for i in range(2)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert guess_unit(one, STAGE).unit == "m"


def test_a_camera_aimed_elsewhere_does_not_decide(tmp_path):
    """A rig of four round the actor and one aimed at the ceiling (or at another stage):
    the four decide."""
    cams = stage(4, 6.0, 0.4)
    K = cams[0].K
    odd = look_at("top", np.array([0.0, 2.5, 3.5]), np.array([0.0, 9.0, 3.6]), K, SIZE)
    point, seeing = where_views_meet([*cams, odd])
    assert odd not in seeing and len(seeing) == 4
    for unit, k in UNITS.items():
        assert guess_unit(_scaled([*cams, odd], k), STAGE).unit == unit


def test_the_camera_rig_node_names_the_unit_it_took_for_a_centimetre_file(tmp_path):
    import nodes
    from nodegraph import Graph, Registry

    reg = Registry()
    nodes.register(reg)
    g = Graph(reg)
    ref = read_rig(TOML)
    f = write("aniposelib", tmp_path, _scaled(list(ref.cameras), 0.01))
    r = g.add_node("rotoscope.camera_rig", params={"method": "calibrated", "file": str(f)})
    g.evaluate()
    (said,) = [w for w in g.warnings(r) if "read as" in w]
    assert said.startswith(f"{f}: lengths read as centimetres (read in cm, a 1.7 m actor ")
    assert "set the camera_rig's `unit` if not" in said
    assert g.value(f"{r}.report")["import"]["units"] == "cm -> m"
    (tmp_path / "m").mkdir()
    g.set_param(r, "file", str(write("aniposelib", tmp_path / "m", list(ref.cameras))))
    g.evaluate()
    assert not [w for w in g.warnings(r) if "read as" in w]  # metres: nothing to say
    assert isinstance(read_rig(f), CameraRig)
