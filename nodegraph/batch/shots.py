"""Shots: one evaluation each, as per-shot overrides of the template's parameters.

A shots CSV has a `shot` column (the shot's name and output folder; default `shot<row>`)
and one column per overridden parameter, named `node.param`; an empty cell keeps the
template's value. Cells are separated by ',', or by ';' or a tab when the header says so
(Excel's CSV where the decimal mark is a comma; a table pasted from a spreadsheet), or as
Excel's `sep=;` first line says; empty columns (Excel's trailing separators) are dropped,
one without a name that holds something is refused. UTF-8, or UTF-16 with its mark
(Excel's "Unicode Text"); the Windows code page of a plain Excel CSV is refused saying
how to save it. In a ';' file a number param's
decimal comma (0,5) is read as a decimal point, with a note in the batch's summary. A
shots folder holds one `*.json` file per shot:
`{"format": "rotograph.shot", "version": 1, "shot": "name", "set": {"node.param": value}}`
(`shot` defaults to the file name's stem). Relative `path` values are resolved against
the CSV's or the shot file's folder, since that is where whoever wrote them was looking."""

from __future__ import annotations

import csv
import io
import json
import re
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import NodeGraphError
from ..fileio import NAME_MAX, MiB, UnreadableFile, read_bounded
from ..graph import Graph
from ..outputs import windows_device
from ..params import short_repr
from .manifest import NAME as MANIFEST_NAME

SHOT_FORMAT, SHOT_VERSION = "rotograph.shot", 1
MAX_SHOTS_BYTES = 64 * MiB  # a shots CSV or shot file: far past any show's
RESERVED = ("shot",)
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]*$")
# the staging folder a shot is evaluated in, `.<name>.partial-XXXXXXXX`, beside its folder
MAX_SHOT_NAME = NAME_MAX - len("..partial-") - 8


@dataclass
class Shot:
    name: str
    overrides: dict[str, Any] = field(default_factory=dict)  # 'node.param' -> text or JSON
    base_dir: Path = Path(".")  # folder relative path values were written against
    # the ';'-separated CSV the shot is a row of, whose decimal commas are decimal marks
    # (Excel writes ';' where the decimal mark is a comma), else ""
    comma_csv: str = ""


class ShotsError(NodeGraphError):
    """A shots file or folder that cannot be read; the message names the row or file."""


def read_shots(source: str | Path) -> list[Shot]:
    source = Path(source)
    if source.is_dir():
        # The folder may also be the batch's output folder: its manifest is not a shot.
        shots = [_read_shot_file(p) for p in sorted(source.glob("*.json"))
                 if p.name != MANIFEST_NAME]
    elif source.exists():  # a device or pipe is refused by the bounded read, by name
        shots = _read_csv(source)
    else:
        raise ShotsError(f"{source}: no such shots file or folder")
    if not shots:
        raise ShotsError(f"{source}: no shots")
    seen: set[str] = set()
    folded: dict[str, str] = {}
    for s in shots:
        if s.name in seen:
            raise ShotsError(f"{source}: shot {s.name!r} appears twice")
        # one folder on a case-insensitive file system (SMB, macOS, Windows): the second
        # shot would be published over the first's files
        other = folded.get(s.name.casefold())
        if other is not None:
            raise ShotsError(f"{source}: shots {other!r} and {s.name!r} differ only in letter "
                             "case, which a case-insensitive file system (SMB, macOS, "
                             "Windows) takes for one folder: rename one")
        seen.add(s.name)
        folded[s.name.casefold()] = s.name
    return shots


def _check_name(name: str, where: str) -> str:
    """The shot's name, which names its output folder: refused now, naming the row or
    file, where the folder could not be made or shared (the OS's "File name too long"
    when the shot ran, a name Windows cannot open, two names Windows takes for one)."""
    if not _NAME.match(name) or name in (".", ".."):
        raise ShotsError(f"{where}: shot name {name!r} must be letters, digits, '_', '-', '.'")
    if len(name.encode()) > MAX_SHOT_NAME:
        raise ShotsError(f"{where}: shot name {short_repr(name, 40)} is {len(name.encode())} "
                         f"bytes long; at most {MAX_SHOT_NAME} fit (a folder name is at most "
                         f"{NAME_MAX} bytes, and the shot's staging folder beside it holds "
                         "the name too)")
    if windows_device(name):
        raise ShotsError(f"{where}: shot name {name!r} is a name Windows reserves for a device "
                         "(CON, PRN, AUX, NUL, COM0-9, LPT0-9, whatever the extension): "
                         "Windows machines sharing the output folder cannot open its folder; "
                         "rename the shot")
    if name.endswith("."):
        raise ShotsError(f"{where}: shot name {name!r} ends in '.', which Windows drops "
                         f"(its folder is {name.rstrip('.')!r} there, another shot's name): "
                         "rename the shot")
    if name.casefold() == MANIFEST_NAME:  # its folder would stand where the manifest goes
        raise ShotsError(f"{where}: shot name {name!r} is the batch's own manifest file "
                         "in the output folder: rename the shot")
    return name


def _read_text(path: Path, what: str) -> str:
    """The file's text: UTF-8, or UTF-16 with its byte-order mark (Excel's "Unicode
    Text", PowerShell's `>`). Other bytes are refused saying how to save the file: Excel's
    plain "CSV" writes the Windows code page, which only "CSV UTF-8" does not."""
    try:
        raw = read_bounded(path, MAX_SHOTS_BYTES, what)
    except UnreadableFile as exc:  # a device, too large
        raise ShotsError(str(exc)) from None
    except OSError as exc:
        raise ShotsError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if raw[:2] in (b"\xff\xfe", b"\xfe\xff"):
        return raw.decode("utf-16", errors="replace")
    try:
        return raw.decode("utf-8").removeprefix("\ufeff")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise ShotsError(f"{path}: not UTF-8 text (byte {exc.start}, line {line}); is it a "
                         f"{what}? A spreadsheet's plain CSV is in the Windows code page: "
                         "save it as UTF-8 (Excel: \"CSV UTF-8\")") from None


_SEP_LINE = re.compile(r'\s*"?sep=(.)"?[,;\t]*\s*', re.IGNORECASE)  # Excel's "sep=;" line


def _delimiter(text: str) -> tuple[str, str]:
    """The CSV's separator and its text from the header on: Excel's `sep=;` first line
    (written so Excel opens the file right) says it; else it is read off the header:
    ',' or, where that line is one cell the others split into columns, ';' (Excel's CSV
    where the decimal mark is a comma: de, fr, ...) or a tab (a table pasted from a
    spreadsheet). Empty cells ending the header (Excel writes them for a column that
    once held something) do not count."""
    lines = text.splitlines(keepends=True)
    first = next((i for i, line in enumerate(lines) if line.strip()), None)
    if first is None:
        return ",", text
    said = _SEP_LINE.fullmatch(lines[first].rstrip("\r\n"))
    if said:
        return said.group(1), "".join(lines[first + 1:])
    head = lines[first].rstrip("\r\n")
    for sep in (",", ";", "\t"):
        cells = [c.strip().strip('"') for c in head.split(sep)]
        while len(cells) > 1 and not cells[-1]:
            cells.pop()
        if len(cells) > 1 and all(c in RESERVED or _REF.match(c) for c in cells):
            return sep, text
    return ",", text


def _read_csv(path: Path) -> list[Shot]:
    sep, text = _delimiter(_read_text(path, "shots CSV (UTF-8)"))
    reader = csv.reader(io.StringIO(text, newline=""), delimiter=sep)
    try:
        rows = list(reader)
    except csv.Error as exc:
        raise ShotsError(f"{path}:{reader.line_num}: not a CSV row ({exc})") from None
    rows = [r for r in rows if any(c.strip() for c in r)]
    if not rows:
        raise ShotsError(f"{path}: empty")
    rows = _unnamed_columns_dropped(path, rows)
    header = [h.strip() for h in rows[0]]
    for col in header:
        if col not in RESERVED and not _is_ref(col):
            raise ShotsError(f"{path}: column {col!r} is neither 'shot' nor NODE.PARAM")
    twice = sorted(c for c, n in Counter(header).items() if n > 1)
    if twice:  # a row's cells are read by column name: one of the two would be lost
        raise ShotsError(f"{path}: column(s) {', '.join(map(repr, twice))} appear more than "
                         "once: keep one per NODE.PARAM")
    shots = []
    for i, row in enumerate(rows[1:], start=2):
        if len(row) > len(header):
            raise ShotsError(f"{path}:{i}: {len(row)} cells for {len(header)} columns")
        cells = dict(zip(header, [c.strip() for c in row], strict=False))
        name = _check_name(cells.get("shot") or f"shot{i - 1:03d}", f"{path}:{i}")
        overrides = {c: v for c, v in cells.items() if c not in RESERVED and v != ""}
        shots.append(Shot(name, overrides, path.parent.resolve(),
                          str(path) if sep == ";" else ""))
    return shots


def _unnamed_columns_dropped(path: Path, rows: list[list[str]]) -> list[list[str]]:
    """The rows without the columns whose header cell is empty and that hold nothing
    (Excel's trailing separators); such a column holding something is refused, naming
    its cell: a value without a NODE.PARAM would be lost unsaid."""
    named = [bool(h.strip()) for h in rows[0]]
    if all(named):
        return rows
    for i, row in enumerate(rows[1:], start=2):
        for col, cell in enumerate(row[:len(named)]):
            if not named[col] and cell.strip():
                raise ShotsError(f"{path}:{i}: column {col + 1} has no name (NODE.PARAM) in "
                                 f"the header but holds {short_repr(cell.strip(), 40)}: name "
                                 "the column, or clear it")
    return [[c for col, c in enumerate(row) if col >= len(named) or named[col]] for row in rows]


def _read_shot_file(path: Path) -> Shot:
    text = _read_text(path, "shot file (UTF-8 JSON)")
    try:
        doc = json.loads(text)
    except ValueError as exc:
        raise ShotsError(f"{path}: cannot read ({exc})") from None
    except RecursionError:
        raise ShotsError(f"{path}: nested too deeply") from None
    if not isinstance(doc, dict) or doc.get("format") != SHOT_FORMAT:
        raise ShotsError(f"{path}: format is not {SHOT_FORMAT!r}")
    if doc.get("version") != SHOT_VERSION:
        raise ShotsError(f"{path}: version {doc.get('version')!r}, expected {SHOT_VERSION}")
    sets = doc.get("set", {})
    if not isinstance(sets, dict) or not all(isinstance(k, str) and _is_ref(k) for k in sets):
        raise ShotsError(f"{path}: 'set' is an object of NODE.PARAM -> value")
    name = _check_name(str(doc.get("shot") or path.stem), str(path))
    return Shot(name, dict(sets), path.parent.resolve())


def _is_ref(text: str) -> bool:
    node, dot, param = text.partition(".")
    return bool(dot and node and param)


_REF = re.compile(r"^[A-Za-z0-9_\-]+\.[A-Za-z_][A-Za-z0-9_]*$")  # a node id . a param


def parse_sets(sets: list[str]) -> dict[str, str]:
    """`--set NODE.PARAM=VALUE` items as overrides for every shot."""
    out = {}
    for item in sets:
        ref, eq, value = item.partition("=")
        if not eq or not _is_ref(ref):
            raise ShotsError(f"--set {item!r}: expected NODE.PARAM=VALUE")
        out[ref] = value
    return out


_COMMA_NUMBER = re.compile(r"[-+]?\d*,\d+")  # 0,5: a number with a decimal comma


def resolve_overrides(g: Graph, shot: Shot, common: dict[str, Any],
                      notes: list[str] | None = None) -> dict[str, Any]:
    """The shot's overrides over the batch-wide ones, relative `path` values made absolute,
    and a number param's decimal comma from a ';'-separated CSV read as a decimal point
    (said once per column in `notes`; only a number param: '1,5' may be a list elsewhere,
    and a ',' or tab table may hold thousands separators, so those are refused by the
    param, saying how to write the number)."""
    merged = {**common, **shot.overrides}
    out = {}
    for ref, value in merged.items():
        node, _, param = ref.partition(".")
        inst = g.nodes.get(node)
        p = inst.type.param(param) if inst is not None and inst.type is not None else None
        own = ref in shot.overrides and isinstance(value, str)
        if (p is not None and p.type == "path" and own and value
                and not Path(value).expanduser().is_absolute()):
            value = str((shot.base_dir / value).resolve())
        elif (p is not None and p.type == "float" and own and shot.comma_csv
              and _COMMA_NUMBER.fullmatch(value.strip())):
            note = (f"{shot.comma_csv}: column {ref}: decimal commas read as decimal points "
                    "(0,5 as 0.5: a ';'-separated CSV, as Excel writes it where the decimal "
                    "mark is a comma)")
            if notes is not None and note not in notes:
                notes.append(note)
            value = value.strip().replace(",", ".")
        out[ref] = value
    return out
