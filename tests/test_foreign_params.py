"""Params as a user types or pastes them: whole numbers written as floats, words where
numbers belong, a pasted file as a choice."""

from __future__ import annotations

import pytest

from nodegraph.declare import Param
from nodegraph.params import ParamError, coerce


def test_a_whole_number_written_as_a_float_is_taken_and_words_are_named() -> None:
    step = Param("step", "int", 1, min=1, max=10**10)
    assert coerce(step, "1e9", from_text=True) == 10**9
    assert coerce(step, "24.0", from_text=True) == 24
    with pytest.raises(ParamError, match=r"step: expected a whole number, got '2\.5'"):
        coerce(step, "2.5", from_text=True)
    with pytest.raises(ParamError, match=r"step: expected a whole number, got 'abc'"):
        coerce(step, "abc", from_text=True)
    fps = Param("fps", "float", 24.0)
    with pytest.raises(ParamError, match=r"fps: expected a number, got 'fast'"):
        coerce(fps, "fast", from_text=True)


def test_a_pasted_file_as_a_param_is_quoted_short() -> None:
    method = Param("method", "choice", "a", choices=("a", "b"))
    with pytest.raises(ParamError) as err:
        coerce(method, "x" * 100_000)
    assert len(str(err.value)) < 200 and "100000 characters" in str(err.value)
