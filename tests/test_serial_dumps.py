"""sysid.serial.dumps writes exactly what ``json.dumps(value, indent=2, allow_nan=False)`` writes
(the artifacts' format, docs/interface.md) for every JSON-plain value, and leaves what it does not
write itself (non-finite floats, non-string keys, other types) to json.dumps with its errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sysid.serial import dumps, plain

_scalars = (st.none() | st.booleans() | st.integers(-10**20, 10**20)
            | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=8))
_plain = st.recursive(
    _scalars | st.lists(st.floats(allow_nan=False, allow_infinity=False), max_size=6),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner,
                                                                max_size=4),
    max_leaves=30)


@settings(max_examples=300, deadline=None)
@given(_plain)
def test_the_same_characters_as_json_dumps_indent_2(value):
    assert dumps(value) == json.dumps(value, indent=2, allow_nan=False)


def test_an_artifact_like_document_and_its_edge_cases():
    value = plain({"a": [1.0, -0.0, 1e-300, 5e300, 0.1], "b": [], "c": {}, "d": [[1.5, 2], [None]],
                   "é\n\"": "ü\t", "e": (1, True, False, None), "f": np.arange(3.0),
                   "g": [math.inf, -math.inf], "h": {"x": [{"y": []}]}})
    assert dumps(value) == json.dumps(value, indent=2, allow_nan=False)
    # not JSON-plain: handed to json.dumps, which writes or refuses it as always
    assert dumps({1: [2.0]}) == json.dumps({1: [2.0]}, indent=2, allow_nan=False)
    assert dumps([np.float64(0.5)]) == json.dumps([np.float64(0.5)], indent=2)
    for bad in ([1.0, math.nan], {"x": math.inf}):
        with pytest.raises(ValueError, match="Out of range float"):
            dumps(bad)
    with pytest.raises(TypeError):
        dumps({"x": object()})
