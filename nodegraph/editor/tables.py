"""List and object params as tables (display-free): rows in, a fresh JSON value out.

A list of numbers is one column; a list of lists (points, [x, y] pairs) one column per
item; an object of scalars ({"20": 3}) two columns, key and value. Every operation returns
the param's new value, written with one SetParam (one undo step per edit)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

Scalar = (int, float, str, bool)


@dataclass(frozen=True)
class Table:
    kind: str  # "numbers" | "lists" | "object"
    columns: tuple[str, ...]
    rows: tuple[tuple[Any, ...], ...]


def table_of(value: Any, default: Any = None) -> Table | None:
    """The value as a table, or None when it is not tabular (it stays JSON text)."""
    v = value if value not in (None, "") else default
    if isinstance(v, list):
        if all(isinstance(x, Scalar) for x in v):
            return Table("numbers", ("value",), tuple((x,) for x in v))
        if all(isinstance(x, list) and all(isinstance(y, Scalar) for y in x) for x in v):
            n = max((len(x) for x in v), default=2)
            names = ("x", "y", "z", "w")[:n] if n <= 4 else tuple(str(i) for i in range(n))
            return Table("lists", names, tuple(tuple(x) + (0.0,) * (n - len(x)) for x in v))
        return None
    if isinstance(v, dict) and v and all(isinstance(x, Scalar) for x in v.values()):
        # (an empty object says nothing of its rows' shape: it stays JSON text)
        return Table("object", ("key", "value"), tuple((str(k), x) for k, x in v.items()))
    return None


def value_of(t: Table) -> Any:
    if t.kind == "numbers":
        return [r[0] for r in t.rows]
    if t.kind == "lists":
        return [list(r) for r in t.rows]
    return {str(r[0]): r[1] for r in t.rows}


def _with(t: Table, rows: list[tuple[Any, ...]]) -> Any:
    return value_of(Table(t.kind, t.columns, tuple(rows)))


def set_cell(t: Table, row: int, col: int, text: str) -> Any:
    """The value with one cell set from its text (numbers stay numbers)."""
    rows = [list(r) for r in t.rows]
    old = rows[row][col]
    rows[row][col] = text if (t.kind == "object" and col == 0) else _parse(text, old)
    return _with(t, [tuple(r) for r in rows])


def add_row(t: Table, after: int | None = None) -> Any:
    """A new row after `after` (default: the end), a copy of its neighbour (or zeros)."""
    rows = list(t.rows)
    i = len(rows) if after is None else after + 1
    base = rows[min(max(i - 1, 0), len(rows) - 1)] if rows else None
    if t.kind == "object":
        keys = {str(r[0]) for r in rows}
        k = next(str(n) for n in range(len(rows) + 1, 10 ** 6) if str(n) not in keys)
        new = (k, base[1] if base else 0)
    else:
        new = tuple(base) if base else tuple(0.0 for _ in t.columns)
    rows.insert(i, new)
    return _with(t, rows)


def remove_row(t: Table, row: int) -> Any:
    return _with(t, [r for i, r in enumerate(t.rows) if i != row])


def move_row(t: Table, row: int, d: int) -> Any:
    """Row `row` moved up (d=-1) or down (d=+1); at an end it stays."""
    rows = list(t.rows)
    j = row + d
    if 0 <= row < len(rows) and 0 <= j < len(rows):
        rows[row], rows[j] = rows[j], rows[row]
    return _with(t, rows)


def _parse(text: str, old: Any) -> Any:
    if isinstance(old, bool):
        return text.strip().lower() in ("1", "true", "yes", "on")
    try:
        f = float(text)
    except (TypeError, ValueError):
        return old if isinstance(old, int | float) else text
    return int(f) if isinstance(old, int) and f.is_integer() else f
