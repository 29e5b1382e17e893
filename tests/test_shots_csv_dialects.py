"""Shots CSVs as spreadsheets save them: Excel where the decimal mark is a comma (de, fr,
...) separates cells with ';', and a table pasted from a spreadsheet with tabs. Such a
header was taken as one column (`shot;timing.amount` passed for NODE.PARAM), the shots
named shot001 ... with one nonsense override, or refused as "2 cells for 1 columns". The
separator is read off the header now; a decimal comma in a number says how to write it."""

from __future__ import annotations

from pathlib import Path

import pytest

from nodegraph.batch.shots import ShotsError, read_shots

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("sep", [";", "\t", ","])
def test_the_separator_is_read_off_the_header(tmp_path, sep) -> None:
    p = tmp_path / "shots.csv"
    p.write_text(sep.join(["shot", "timing.amount", "bvh.unit"]) + "\n"
                 + sep.join(["A", "0.5", "m"]) + "\n" + sep.join(["B", "", "cm"]) + "\n")
    got = read_shots(p)
    assert [(s.name, s.overrides) for s in got] == [
        ("A", {"timing.amount": "0.5", "bvh.unit": "m"}), ("B", {"bvh.unit": "cm"})]


def test_a_semicolon_csv_keeps_its_decimal_commas_and_says_how_to_write_them(tmp_path):
    from nodegraph.batch.runner import BatchOptions, run_batch

    p = tmp_path / "shots.csv"
    p.write_text('shot;timing.amount;bvh.filename\nA;0,5;"walk, take 1.bvh"\n')
    (shot,) = read_shots(p)
    assert shot.overrides == {"timing.amount": "0,5", "bvh.filename": "walk, take 1.bvh"}
    report = run_batch(BatchOptions(template=ROOT / "graphs" / "walk_cycle.graph.json",
                                    shots=p, out=tmp_path / "out", progress=False))
    (outcome,) = report.outcomes
    assert outcome.status == "failed" and outcome.seconds == 0.0
    assert "expected a number, got '0,5' (a decimal comma: write 0.5)" in \
        outcome.errors[0]["message"]


def test_a_header_that_is_no_column_list_in_any_separator_is_still_refused(tmp_path):
    p = tmp_path / "shots.csv"
    p.write_text("shot;timing amount\nA;0.5\n")
    with pytest.raises(ShotsError, match="neither 'shot' nor NODE.PARAM"):
        read_shots(p)
