"""What the benches print with `--json`: one JSON object on the last line."""

from __future__ import annotations

import json


def rounded(v: object) -> object:
    """Floats to 6 decimals (in lists too): the figures, not the float noise."""
    if isinstance(v, float):
        return round(v, 6)
    return [rounded(x) for x in v] if isinstance(v, list) else v


def json_line(res: dict[str, object]) -> str:
    """The bench's `--json` line: every figure of `res`, rounded."""
    return json.dumps({k: rounded(v) for k, v in res.items()})
