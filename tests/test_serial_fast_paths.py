"""The fast paths of the one JSON converter (sysid.serial: finite floats and lists of them in
``plain``, ``float`` and ``tuple[float, ...]`` in ``decode``) keep the rule of
docs/interface.md, "Numbers in the artifacts": inf as "inf", NaN as null, numpy scalars as
python numbers, and a wrong element named in the error."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sysid.errors import ArtifactError
from sysid.serial import decode, plain


def test_plain_lists_of_floats_follow_the_number_rule():
    value = (1.5, math.inf, -math.inf, math.nan, np.float64(2.0), np.float64(math.nan), True,
             3, np.int64(4), None, "x", [0.25, math.inf], (np.bool_(False),))
    out = plain(value)
    assert out == [1.5, "inf", "-inf", None, 2.0, None, True, 3, 4, None, "x", [0.25, "inf"],
                   [False]]
    assert [type(v) for v in out[4:9]] == [float, type(None), bool, int, int]
    assert plain(math.inf) == "inf" and plain(math.nan) is None and plain(-0.0) == 0.0


@given(st.lists(st.floats(allow_nan=True, allow_infinity=True)))
def test_float_lists_round_trip(xs):
    """decode(tuple[float, ...], plain(xs)) gives xs back (NaN as NaN)."""
    back = decode(tuple[float, ...], plain(tuple(xs)))
    assert len(back) == len(xs)
    for a, b in zip(xs, back, strict=True):
        assert (math.isnan(a) and math.isnan(b)) or (a == b and type(b) is float)


def test_decode_float_tuple_reads_ints_and_names_a_bad_element():
    assert decode(tuple[float, ...], [1, 2.5, "inf", None])[:3] == (1.0, 2.5, math.inf)
    assert type(decode(tuple[float, ...], [1])[0]) is float
    assert type(decode(float, 3)) is float
    with pytest.raises(ArtifactError, match=r"curve\[2\]: expected a number"):
        decode(tuple[float, ...], [1.0, 2.0, "x"], what="curve")
    with pytest.raises(ArtifactError, match=r"curve\[0\]: expected a number"):
        decode(tuple[float, ...], [True], what="curve")
    with pytest.raises(ArtifactError, match="gain: expected a number"):
        decode(float, "fast", what="gain")
