"""The TOML writer reads back equal with tomllib; the serve command refuses bad options."""

from __future__ import annotations

import math
import tomllib

import pytest
from hypothesis import given
from hypothesis import strategies as st

from rocsafe_dbn.app.tomlwrite import dumps
from rocsafe_dbn.cli.main import main

scalars = st.one_of(
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.floats(allow_nan=False),
    st.text(max_size=12),
)
keys = st.text(min_size=1, max_size=8)
values = st.one_of(scalars, st.lists(scalars, max_size=4), st.lists(st.lists(st.integers(), max_size=3), max_size=3))
tables = st.dictionaries(keys, values, max_size=5)


@given(st.dictionaries(keys, st.one_of(tables, st.lists(tables, min_size=1, max_size=3)), max_size=4))
def test_documents_read_back_equal(document):
    assert tomllib.loads(dumps(document)) == document


def test_special_values():
    document = {"comms": {"range": math.inf, "model": 'say "hi"\n'}, "agent": [{"start": [1, 2]}, {"fpr": 0.1}]}
    assert tomllib.loads(dumps(document)) == document
    assert "range = inf" in dumps(document)
    assert tomllib.loads(dumps({"a": {"b": None, "c": 1}})) == {"a": {"c": 1}}


@pytest.mark.parametrize("argv", [["--port", "0"], ["--tiles", "http://tiles/no-placeholders.png"], ["--jobs", "0"]])
def test_serve_refuses_bad_options(argv, capsys):
    assert main(["serve", *argv]) == 2
    assert "error" in capsys.readouterr().err
