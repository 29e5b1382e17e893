"""Shots CSVs as spreadsheets save them: Excel where the decimal mark is a comma (de, fr,
...) separates cells with ';', and a table pasted from a spreadsheet with tabs. Such a
header was taken as one column (`shot;timing.amount` passed for NODE.PARAM), the shots
named shot001 ... with one nonsense override, or refused as "2 cells for 1 columns". The
separator is read off the header now. A ';' file's decimal comma in a number param is read
as a decimal point, with a note; elsewhere a decimal comma says how to write it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from nodegraph import Graph
from nodegraph.batch.shots import ShotsError, read_shots, resolve_overrides

ROOT = Path(__file__).resolve().parents[1]
WALK = ROOT / "graphs" / "walk_cycle.graph.json"


@pytest.mark.parametrize("sep", [";", "\t", ","])
def test_the_separator_is_read_off_the_header(tmp_path, sep) -> None:
    p = tmp_path / "shots.csv"
    p.write_text(sep.join(["shot", "timing.amount", "bvh.unit"]) + "\n"
                 + sep.join(["A", "0.5", "m"]) + "\n" + sep.join(["B", "", "cm"]) + "\n")
    got = read_shots(p)
    assert [(s.name, s.overrides) for s in got] == [
        ("A", {"timing.amount": "0.5", "bvh.unit": "m"}), ("B", {"bvh.unit": "cm"})]


def test_a_semicolon_csvs_decimal_commas_are_read_in_number_params_with_a_note(tmp_path):
    # Excel writes ';' only where the decimal mark is a comma: 0,5 there is 0.5. Not in a
    # list param ('1,5': keyframes 1 and 5) nor an int one, which refuses it as before.
    from nodegraph.batch.runner import BatchOptions, run_batch, summary_table

    p = tmp_path / "shots.csv"
    p.write_text('shot;timing.amount;bvh.filename;footprints.keyframes;hip_sway.factor\n'
                 'A;0,5;"walk, take 1.bvh";1,5;1.25\nB;-0,25;;;\n')
    a, b = read_shots(p)
    assert a.overrides["timing.amount"] == "0,5"  # as written: the param's type decides
    g = Graph.from_document(json.loads(WALK.read_text()), WALK.parent)
    notes: list[str] = []
    assert resolve_overrides(g, a, {}, notes) == {
        "timing.amount": "0.5", "bvh.filename": "walk, take 1.bvh",
        "footprints.keyframes": "1,5", "hip_sway.factor": "1.25"}
    assert resolve_overrides(g, b, {"hip_sway.factor": "1,5"}, notes) == {
        "timing.amount": "-0.25", "hip_sway.factor": "1,5"}  # --set: not the CSV's
    assert notes == [f"{p}: column timing.amount: decimal commas read as decimal points (0,5 "
                     "as 0.5: a ';'-separated CSV, as Excel writes it where the decimal mark "
                     "is a comma)"]
    p.write_text("shot;timing.amount\nA;0,5\n")
    report = run_batch(BatchOptions(template=WALK, shots=p, out=tmp_path / "out",
                                    progress=False))
    (outcome,) = report.outcomes
    assert outcome.status == "done", outcome.errors
    assert notes[0] in summary_table(report)


@pytest.mark.parametrize("sep", ["\t", ","])
def test_a_decimal_comma_elsewhere_says_how_to_write_it(tmp_path, sep) -> None:
    # a tab table pasted from an English sheet may hold 1,500 (thousands): not guessed
    from nodegraph.batch.runner import BatchOptions, prepare

    p = tmp_path / "shots.csv"
    p.write_text(f'shot{sep}timing.amount\nA{sep}"0,5"\n')
    (shot,) = read_shots(p)
    _, (outcome,), _ = prepare(BatchOptions(template=WALK, shots=p, out=tmp_path / "out"),
                               tmp_path / "out", {"shots": {}}, [shot])
    assert outcome.status == "failed" and outcome.seconds == 0.0
    assert "expected a number, got '0,5' (a decimal comma: write 0.5)" in \
        outcome.errors[0]["message"]


def test_a_header_that_is_no_column_list_in_any_separator_is_still_refused(tmp_path):
    p = tmp_path / "shots.csv"
    p.write_text("shot;timing amount\nA;0.5\n")
    with pytest.raises(ShotsError, match="neither 'shot' nor NODE.PARAM"):
        read_shots(p)


@pytest.mark.parametrize("text", [
    "shot;timing.amount;;\r\nA;0,5;;\r\nB;0,7;;\r\n",  # Excel: a column that once held text
    'sep=;\r\nshot;timing.amount\r\nA;0,5\r\nB;0,7\r\n',  # Excel's own separator line
    '"sep=;"\nshot;;timing.amount\nA;;0,5\nB;;0,7\n',  # an empty column between
])
def test_excels_separator_line_and_empty_columns_are_read(tmp_path, text) -> None:
    # were "2 cells for 1 columns" or "column 'sep=;' is neither 'shot' nor NODE.PARAM"
    p = tmp_path / "shots.csv"
    p.write_bytes(text.encode())
    got = read_shots(p)
    assert [(s.name, s.overrides) for s in got] == [("A", {"timing.amount": "0,5"}),
                                                    ("B", {"timing.amount": "0,7"})]
    assert all(s.comma_csv == str(p) for s in got)  # ';': its decimal commas are marks


def test_a_column_without_a_name_that_holds_something_is_refused_naming_the_cell(tmp_path):
    p = tmp_path / "shots.csv"
    p.write_text("shot;timing.amount;\nA;0,5;\nB;0,7;take 2 was better\n")
    with pytest.raises(ShotsError, match=r"shots\.csv:3: column 3 has no name \(NODE\.PARAM\) "
                       r"in the header but holds 'take 2 was better': name the column, or "
                       "clear it"):
        read_shots(p)


def test_excels_unicode_text_reads_and_its_code_page_csv_says_how_to_save(tmp_path) -> None:
    # Excel's "Unicode Text" is UTF-16 with tabs; its plain "CSV" the Windows code page
    p = tmp_path / "shots.csv"
    p.write_bytes("shot\ttiming.amount\tbvh.filename\r\nA\t0.5\tÜberlauf.bvh\r\n"
                  .encode("utf-16"))
    (shot,) = read_shots(p)
    assert shot.overrides == {"timing.amount": "0.5", "bvh.filename": "Überlauf.bvh"}
    p.write_bytes("shot;timing.amount;bvh.filename\r\nA;0,5;Überlauf.bvh\r\n".encode("cp1252"))
    with pytest.raises(ShotsError, match=r"shots\.csv: not UTF-8 text \(byte 39, line 2\); is "
                       r"it a shots CSV \(UTF-8\)\? A spreadsheet's plain CSV is in the Windows "
                       r"code page: save it as UTF-8 \(Excel: \"CSV UTF-8\"\)"):
        read_shots(p)
