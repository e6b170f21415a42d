"""A study's analyses between grids are kept like its decoders: a resumed study reads them back."""

import math

import numpy as np
import pytest


CALLS = []


def _analysis(item):
    CALLS.append(item)
    return {"value": np.float64(item) * 2, "draws": np.arange(3), "pair": (1, 2), "nan": float("nan")}


def test_a_kept_result_is_read_back_not_computed_again(ctx):
    CALLS.clear()
    parts = [{"participant": "P01", "x": 1}, {"participant": "P02", "x": 1}]
    first = ctx.map_keyed("q2", _analysis, [1, 2], parts)
    assert CALLS == [1, 2]
    # fresh results come back as kept ones do: plain JSON types, NaN kept as NaN
    assert first[0]["value"] == 2.0 and first[1]["draws"] == [0, 1, 2] and first[0]["pair"] == [1, 2]
    assert type(first[0]["value"]) is float and math.isnan(first[0]["nan"])
    prepared = []
    again = ctx.map_keyed("q2", _analysis, lambda i: prepared.append(i) or [1, 2][i], parts)
    assert CALLS == [1, 2] and prepared == []  # nothing computed, and nothing prepared for it
    assert again[1] == {**first[1], "nan": again[1]["nan"]} and math.isnan(again[1]["nan"])
    # what decides a result is its key: other options, or another question's run, compute again
    third = ctx.map_keyed("q2", _analysis, [1, 2], [parts[0], {"participant": "P02", "x": 2}])
    assert CALLS == [1, 2, 2] and third[0] == {**first[0], "nan": third[0]["nan"]}
    ctx.map_keyed("q3", _analysis, [1], parts[:1])
    assert CALLS == [1, 2, 2, 1]
