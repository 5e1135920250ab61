"""The result's JSON form: the indented text reads back as the compact one, its lists on one line."""

import json

import pytest
from conftest import min_jerk_demo

from cdmp import DMP, Problem, SafeSet, Sphere, solve


@pytest.fixture(scope="module")
def result():
    dmp = DMP().fit(*min_jerk_demo([0, 0, 0], [1, 0, 0.3]))
    return solve(Problem(dmp, SafeSet(avoid=[Sphere([0.5, 0.0, 0.2], 0.05)])), method="exact")


def test_indented_json_reads_back_as_the_compact_json(result):
    assert json.loads(result.to_json(indent=1)) == json.loads(result.to_json())


def test_indented_json_writes_each_list_on_one_line(result):
    lines = result.to_json(indent=1).splitlines()
    n = len(result.trajectory["t"])
    assert len(lines) < 200 < n  # a line per field, not per number
    (t_line,) = [line for line in lines if line.lstrip().startswith('"t": [')]
    assert json.loads("{" + t_line.rstrip(",") + "}")["t"] == result.trajectory["t"].tolist()


def test_a_message_holding_the_markers_character_is_written_as_it_is(result, monkeypatch):
    monkeypatch.setattr(result, "message", "odd \0" + "0 text")
    text = result.to_json(indent=1)
    assert json.loads(text)["message"] == "odd \0" + "0 text"
    assert json.loads(text) == json.loads(result.to_json())
