"""Scenario files: a valid one becomes the Problem it describes; every invalid one is refused with a
one-line message naming the file and the field."""

import copy
import itertools
import os
import warnings

import numpy as np
import pytest
import yaml
from conftest import min_jerk_demo

from cdmp import Box, Moving, Sphere
from cdmp.scenario import ScenarioError, load_scenario

START, GOAL = [0.0, 0.0, 0.0], [0.6, 0.0, 0.0]
DELETE = object()

BASE = {
    "demonstration": {"file": "demo.csv"},
    "safe_set": {"avoid": [{"type": "sphere", "center": [0.3, 0.3, 0.0], "radius": 0.1}]},
}


def write_csv(path, T, Y, header=None):
    header = header or ",".join(["t"] + ["xyz"[i] if i < 3 else f"q{i}" for i in range(Y.shape[1])])
    rows = [header] + [",".join(repr(float(v)) for v in (t, *y)) for t, y in zip(T, Y)]
    path.write_text("\n".join(rows) + "\n")


def changed(base, changes):
    """A deep copy of ``base`` with ``{"a.b.0.c": value}`` set (``DELETE`` removes the key)."""
    data = copy.deepcopy(base)
    for dotted, value in changes.items():
        *parents, last = [int(k) if k.isdigit() else k for k in dotted.split(".")]
        node = data
        for key in parents:
            if isinstance(node, dict) and key not in node:
                node[key] = {}
            node = node[key]
        if value is DELETE:
            del node[last]
        else:
            node[last] = value
    return data


@pytest.fixture
def folder(tmp_path):
    """A folder with demo.csv: a 3-D minimum-jerk motion from START to GOAL over 1 s, 30 samples."""
    write_csv(tmp_path / "demo.csv", *min_jerk_demo(START, GOAL, duration=1.0, n=30, lift=0.05))
    return tmp_path


def load(folder, data=None, text=None):
    path = folder / "scenario.yaml"
    path.write_text(text if text is not None else yaml.safe_dump(data))
    return load_scenario(path)


def refusal(folder, data=None, text=None):
    with pytest.raises(ScenarioError) as info:
        load(folder, data, text)
    message = str(info.value)
    assert "\n" not in message and "Traceback" not in message
    return message


# ------------------------------------------------------------------------------ valid scenarios
def test_valid_scenario_becomes_the_problem_it_describes(folder):
    data = changed(
        BASE,
        {
            "dmp": {"n_basis": 12, "alpha_z": 30.0, "alpha_s": 3.0},
            "goal": [0.6, 0.1, 0.0],
            "tau": 2.0,
            "safe_set.avoid": [
                {"type": "sphere", "center": [0.3, 0.3, 0.0], "radius": 0.1, "velocity": [0.0, 0.01, 0.0]},
                {"type": "box", "center": [0.3, -0.3, 0.0], "half_extents": [0.05, 0.05, 0.05]},
            ],
            "safe_set.stay_inside": [
                {"type": "box", "center": [0.3, 0.0, 0.0], "half_extents": [1.0, 1.0, 1.0]}
            ],
            "safe_set.blend": 0.01,
            "safe_set.margin": 0.005,
            "zbf": {"gamma": 5.0},
            "max_deviation": 0.2,
            "limits": {"max_speed": 2.0, "max_acceleration": [10.0, 10.0, 10.0]},
            "via_points": [{"t": 1.0, "point": [0.3, 0.05, 0.0], "tolerance": 0.1}],
            "solver": {"method": "collocation", "n_points": 40, "time_limit": 2.5},
        },
    )
    scenario = load(folder, data)
    p = scenario.problem
    assert (p.dmp.n_basis, p.dmp.alpha_z, p.dmp.beta_z, p.dmp.alpha_s) == (12, 30.0, 7.5, 3.0)
    np.testing.assert_allclose(p.dmp.y0, START, atol=1e-12)  # default: the first demo sample
    np.testing.assert_allclose(p.dmp.goal, [0.6, 0.1, 0.0])
    assert p.dmp.tau == 2.0 and p.t_end == 6.0
    avoid, inside = p.safe_set.avoid, p.safe_set.stay_inside
    assert isinstance(avoid[0], Moving) and isinstance(avoid[0].shape, Sphere)
    np.testing.assert_allclose(avoid[0].velocity, [0.0, 0.01, 0.0])
    assert isinstance(avoid[1], Box) and isinstance(inside[0], Box)
    assert (p.safe_set.blend, p.safe_set.margin, p.gamma, p.epsilon) == (0.01, 0.005, 5.0, 0.2)
    np.testing.assert_allclose(p.limits.max_speed, [2.0])
    np.testing.assert_allclose(p.limits.max_acceleration, [10.0, 10.0, 10.0])
    assert p.via_points[0].t == 1.0 and p.via_points[0].tolerance == 0.1
    assert (scenario.method, scenario.n_points, scenario.time_limit) == ("collocation", 40, 2.5)


def test_defaults_come_from_the_demonstration_and_the_exact_solver(folder):
    scenario = load(folder, BASE)
    T, Y = scenario.demonstration
    p = scenario.problem
    np.testing.assert_allclose(p.dmp.y0, Y[0])
    np.testing.assert_allclose(p.dmp.goal, Y[-1])
    assert p.dmp.tau == pytest.approx(T[-1] - T[0])
    assert (p.dmp.n_basis, p.gamma, p.epsilon) == (20, 10.0, None)
    assert (scenario.method, scenario.n_points, scenario.time_limit) == ("exact", None, None)


def test_inline_points_give_the_same_dmp_as_the_csv(folder):
    T, Y = load(folder, BASE).demonstration
    from_csv = load(folder, BASE).problem.dmp
    inline = load(folder, changed(BASE, {"demonstration": {"points": {"t": T.tolist(), "y": Y.tolist()}}}))
    np.testing.assert_allclose(inline.problem.dmp.weights, from_csv.weights)


def test_csv_path_is_relative_to_the_scenario_file(folder, monkeypatch, tmp_path_factory):
    (folder / "sub").mkdir()
    (folder / "demo.csv").rename(folder / "sub" / "demo.csv")
    path = folder / "sub" / "scenario.yaml"
    path.write_text(yaml.safe_dump(BASE))
    monkeypatch.chdir(tmp_path_factory.mktemp("elsewhere"))
    assert load_scenario(path).problem.dmp.n_dims == 3


def test_exponent_without_a_dot_is_a_number(folder):
    text = yaml.safe_dump(BASE) + "zbf: {gamma: 1e1}\n"
    assert load(folder, text=text).problem.gamma == 10.0


@pytest.mark.parametrize(
    "shape",
    [
        {"type": "capsule", "a": [0.3, 0.3, -0.1], "b": [0.3, 0.3, 0.1], "radius": 0.05},
        {"type": "cylinder", "a": [0.3, 0.3, -0.1], "b": [0.3, 0.3, 0.1], "radius": 0.05},
        {"type": "halfspace", "normal": [0.0, 0.0, 1.0], "offset": -0.5},
        {
            "type": "polytope",
            "A": [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]],
            "b": [0.4, -0.2, 0.4, -0.2, 0.1, 0.1],
        },
        {
            "type": "cone",
            "base": [0.3, 0.3, -0.1],
            "axis": [0, 0, 1],
            "height": 0.2,
            "base_radius": 0.05,
            "top_radius": 0.0,
        },
    ],
    ids=lambda s: s["type"],
)
def test_every_shape_type_is_accepted(folder, shape):
    safe = load(folder, changed(BASE, {"safe_set.avoid": [shape]})).problem.safe_set
    assert safe.avoid[0].kind == shape["type"]


# ------------------------------------------------------------------------------ invalid scenarios
SPHERE = "safe_set.avoid.0"
VIA = {"t": 0.5, "point": [0.3, 0.0, 0.0], "tolerance": 0.05}

INVALID = {
    "negative radius": ({f"{SPHERE}.radius": -1.0}, "safe_set.avoid[0].radius must be > 0"),
    "zero radius": ({f"{SPHERE}.radius": 0}, "safe_set.avoid[0].radius must be > 0"),
    "nan radius": ({f"{SPHERE}.radius": float("nan")}, "safe_set.avoid[0].radius must be a finite"),
    "inf center": (
        {f"{SPHERE}.center": [0.3, float("inf"), 0]},
        "safe_set.avoid[0].center[1] must be a finite",
    ),
    "text radius": ({f"{SPHERE}.radius": "0.1m"}, "safe_set.avoid[0].radius must be a number"),
    "bool radius": ({f"{SPHERE}.radius": True}, "safe_set.avoid[0].radius must be a number"),
    "unknown top-level field": ({"colour": "red"}, "colour is not a known field"),
    "unknown shape field": ({f"{SPHERE}.raduis": 0.1}, "safe_set.avoid[0].raduis is not a known field"),
    "unknown shape type": ({f"{SPHERE}.type": "torus"}, "safe_set.avoid[0].type 'torus' is not a shape type"),
    "shape without type": ({f"{SPHERE}.type": DELETE}, "safe_set.avoid[0] needs a 'type'"),
    "shape missing a field": ({f"{SPHERE}.radius": DELETE}, "safe_set.avoid[0].radius is required"),
    "2-D shape in 3-D": ({f"{SPHERE}.center": [0.3, 0.3]}, "safe_set.avoid[0] is a 2-D sphere"),
    "box with a flat side": (
        {SPHERE: {"type": "box", "center": [0.3, 0.3, 0], "half_extents": [0.1, 0, 0.1]}},
        "safe_set.avoid[0].half_extents must all be > 0",
    ),
    "box with 2 half extents": (
        {SPHERE: {"type": "box", "center": [0.3, 0.3, 0], "half_extents": [0.1, 0.1]}},
        "safe_set.avoid[0].half_extents must have 3 coordinates",
    ),
    "box rounding too large": (
        {SPHERE: {"type": "box", "center": [0.3, 0.3, 0], "half_extents": [0.1, 0.1, 0.1], "rounding": 0.2}},
        "safe_set.avoid[0].rounding must be",
    ),
    "degenerate capsule": (
        {SPHERE: {"type": "capsule", "a": [0.3, 0.3, 0], "b": [0.3, 0.3, 0], "radius": 0.1}},
        "safe_set.avoid[0].a and b must differ",
    ),
    "cone without radius": (
        {
            SPHERE: {
                "type": "cone",
                "base": [0.3, 0.3, 0],
                "axis": [0, 0, 1],
                "height": 0.1,
                "base_radius": 0,
                "top_radius": 0,
            }
        },
        "safe_set.avoid[0].base_radius and",
    ),
    "negative cone height": (
        {
            SPHERE: {
                "type": "cone",
                "base": [0.3, 0.3, 0],
                "axis": [0, 0, 1],
                "height": -0.1,
                "base_radius": 0.1,
                "top_radius": 0,
            }
        },
        "safe_set.avoid[0].height must be > 0",
    ),
    "velocity of wrong size": ({f"{SPHERE}.velocity": [0.1, 0]}, "safe_set.avoid[0].velocity must have 3"),
    "moving halfspace": (
        {SPHERE: {"type": "halfspace", "normal": [0, 0, 1], "offset": -1, "velocity": [0, 0, 1]}},
        "safe_set.avoid[0]: a halfspace is unbounded",
    ),
    "bad stay-inside shape": (
        {"safe_set.stay_inside": [{"type": "sphere", "center": [0, 0, 0], "radius": -2}]},
        "safe_set.stay_inside[0].radius must be > 0",
    ),
    "empty safe set": ({"safe_set.avoid": []}, "safe_set: a safe set needs at least one shape"),
    "missing safe set": ({"safe_set": DELETE}, "safe_set is required"),
    "negative blend": ({"safe_set.blend": -0.01}, "safe_set.blend must be >= 0"),
    "negative margin": ({"safe_set.margin": -0.01}, "safe_set.margin must be >= 0"),
    "negative gamma": ({"zbf": {"gamma": -1.0}}, "zbf.gamma must be > 0"),
    "unknown zbf field": ({"zbf": {"alpha": 1.0}}, "zbf.alpha is not a known field (known: gamma)"),
    "negative max deviation": ({"max_deviation": -0.1}, "max_deviation must be > 0"),
    "speed limit per axis of wrong size": ({"limits": {"max_speed": [1.0, 1.0]}}, "limits.max_speed must be"),
    "negative acceleration limit": (
        {"limits": {"max_acceleration": -1.0}},
        "limits.max_acceleration must be",
    ),
    "start of wrong size": ({"start": [0.0, 0.0]}, "start must have 3 coordinates"),
    "goal of wrong size": ({"goal": [0.6, 0.0, 0.0, 0.0]}, "goal must have 3 coordinates"),
    "start inside an obstacle": (
        {f"{SPHERE}.center": [0.0, 0.0, 0.0], f"{SPHERE}.radius": 0.05},
        "start [0.0, 0.0, 0.0] is not in the safe set",
    ),
    "goal inside an obstacle": ({"goal": [0.3, 0.3, 0.0]}, "goal [0.3, 0.3, 0.0] is not in the safe set"),
    "start outside the workspace": (
        {"safe_set.stay_inside": [{"type": "sphere", "center": [0.6, 0, 0], "radius": 0.3}]},
        "start",
    ),
    "negative tau": ({"tau": -1.0}, "tau must be > 0"),
    "via point of wrong size": (
        {"via_points": [dict(VIA, point=[0.3, 0.0])]},
        "via_points[0].point must have 3",
    ),
    "via point without tolerance": (
        {"via_points": [dict(VIA, tolerance=0.0)]},
        "via_points[0].tolerance must be > 0",
    ),
    "via point after the horizon": (
        {"via_points": [dict(VIA, t=10.0)]},
        "via_points[0].t must be from 0 to t_end = 3 tau = 3 s, got 10.0",
    ),
    "zero basis functions": ({"dmp": {"n_basis": 0}}, "dmp.n_basis must be a positive integer"),
    "fractional basis functions": ({"dmp": {"n_basis": 2.5}}, "dmp.n_basis must be an integer"),
    "negative alpha_z": ({"dmp": {"alpha_z": -25.0}}, "dmp.alpha_z must be finite and > 0"),
    "unknown solver method": ({"solver": {"method": "magic"}}, "solver.method must be one of"),
    "one point": ({"solver": {"n_points": 1}}, "solver.n_points must be >= 2"),
    "absurdly many points": ({"solver": {"n_points": 10**7}}, "solver.n_points must be <= 20000"),
    "zero time limit": ({"solver": {"time_limit": 0.0}}, "solver.time_limit must be > 0"),
    "overflowing start": ({"start": [1e300, 0.0, 0.0]}, "start[0] must be <= 1e+09"),
    "ragged polytope": (
        {"safe_set.avoid": [{"type": "polytope", "A": [[1, 0, 0], [0, 1]], "b": [1, 1]}]},
        "safe_set.avoid[0].A must be rows of equal length",
    ),
    "missing demonstration": ({"demonstration": DELETE}, "demonstration is required"),
    "two demonstrations": (
        {"demonstration.points": {"t": [0, 1, 2, 3], "y": [[0]] * 4}},
        "demonstration needs exactly one of 'file'",
    ),
    "inline nan": (
        {"demonstration": {"points": {"t": [0, 1, 2, 3], "y": [[0, 0, 0]] * 3 + [[0, float("nan"), 0]]}}},
        "demonstration.points.y[3][1] must be a finite number",
    ),
    "inline times not increasing": (
        {"demonstration": {"points": {"t": [0, 1, 1, 3], "y": [[0, 0, 0]] * 4}}},
        "demonstration.points.t[2] t = 1 is not after",
    ),
    "inline too few samples": (
        {"demonstration": {"points": {"t": [0, 1, 2], "y": [[0, 0, 0]] * 3}}},
        "demonstration.points has 3 samples",
    ),
    "inline ragged samples": (
        {"demonstration": {"points": {"t": [0, 1, 2, 3], "y": [[0, 0, 0]] * 3 + [[0, 0]]}}},
        "demonstration.points.y[3] has 2 coordinates",
    ),
    "inline t and y of different lengths": (
        {"demonstration": {"points": {"t": [0, 1, 2, 3, 4], "y": [[0, 0, 0]] * 4}}},
        "demonstration.points.y has 4 samples but t has 5",
    ),
    "missing csv": ({"demonstration.file": "nope.csv"}, "nope.csv: file not found"),
}


@pytest.mark.parametrize("changes, expected", INVALID.values(), ids=INVALID.keys())
def test_invalid_scenario_is_refused_naming_file_and_field(folder, changes, expected):
    message = refusal(folder, changed(BASE, changes))
    assert message.startswith(str(folder / ("nope.csv" if "nope.csv" in expected else "scenario.yaml")))
    assert expected in message


RAW = {
    "malformed YAML": ("safe_set: {avoid: [\n", "invalid YAML"),
    "bad indentation": ("demonstration:\n  file: demo.csv\n safe_set: 1\n", "line 3"),
    "duplicate key": ("demonstration: {file: demo.csv}\ndemonstration: {file: demo.csv}\n", "duplicate key"),
    "a list at the top": ("- demonstration\n- safe_set\n", "must be a YAML mapping"),
    "empty file": ("", "is empty"),
    "nan in YAML": (yaml.safe_dump(BASE) + "zbf: {gamma: .nan}\n", "zbf.gamma must be a finite number"),
    "inf in YAML": (yaml.safe_dump(BASE) + "max_deviation: .inf\n", "max_deviation must be a finite number"),
}


@pytest.mark.parametrize("text, expected", RAW.values(), ids=RAW.keys())
def test_malformed_yaml_is_refused_naming_the_file(folder, text, expected):
    message = refusal(folder, text=text)
    assert message.startswith(f"{folder / 'scenario.yaml'}: ") and expected in message


def test_missing_scenario_file_is_refused(tmp_path):
    with pytest.raises(ScenarioError, match=r"absent\.yaml: file not found$"):
        load_scenario(tmp_path / "absent.yaml")


GOOD_ROWS = [f"{0.1 * k:.1f},{0.01 * k},0,0" for k in range(8)]
CSV = {
    "nan value": (
        ["t,x,y,z"] + GOOD_ROWS[:3] + ["0.3,nan,0,0"] + GOOD_ROWS[4:],
        "row 5 column 'x': nan is not finite",
    ),
    "inf value": (
        ["t,x,y,z"] + GOOD_ROWS[:3] + ["0.3,0,inf,0"] + GOOD_ROWS[4:],
        "row 5 column 'y': inf is not finite",
    ),
    "text value": (
        ["t,x,y,z"] + GOOD_ROWS[:2] + ["0.2,0,abc,0"] + GOOD_ROWS[3:],
        "row 4 column 'y': 'abc' is not a number",
    ),
    "empty value": (
        ["t,x,y,z"] + GOOD_ROWS[:2] + ["0.2,0,,0"] + GOOD_ROWS[3:],
        "row 4 column 'y': '' is not a number",
    ),
    "time going back": (
        ["t,x,y,z"] + GOOD_ROWS[:4] + ["0.2,0,0,0"] + GOOD_ROWS[5:],
        "row 6 t = 0.2 is not after",
    ),
    "repeated time": (
        ["t,x,y,z"] + GOOD_ROWS[:4] + ["0.3,0,0,0"] + GOOD_ROWS[5:],
        "row 6 t = 0.3 is not after",
    ),
    "too few samples": (["t,x,y,z"] + GOOD_ROWS[:3], "has 3 samples, a demonstration needs at least 4"),
    "no header": (GOOD_ROWS, "row 1 must be a header 't,x,y,...'"),
    "header without coordinates": (["t"] + ["0"] * 5, "row 1 must be a header"),
    "ragged row": (
        ["t,x,y,z"] + GOOD_ROWS[:5] + ["0.5,0,0"] + GOOD_ROWS[6:],
        "row 7 has 3 values, the header has 4",
    ),
    "empty file": ([], "is empty"),
    "overflowing value": (
        ["t,x,y,z"] + GOOD_ROWS[:3] + ["0.3,1e300,0,0"] + GOOD_ROWS[4:],
        "row 5 column 'x': 1e300 is too large",
    ),
    "2-D demonstration for a 3-D obstacle": (
        ["t,x,y"] + [r[:-2] for r in GOOD_ROWS],
        "safe_set.avoid[0] is a 3-D sphere",
    ),
}


@pytest.mark.parametrize("lines, expected", CSV.values(), ids=CSV.keys())
def test_invalid_csv_is_refused_naming_file_and_row(folder, lines, expected):
    (folder / "demo.csv").write_text("\n".join(lines) + "\n")
    message = refusal(folder, BASE)
    blamed = "scenario.yaml" if expected.startswith("safe_set") else "demo.csv"
    assert message.startswith(f"{folder / blamed}: ") and expected in message


def test_only_the_first_of_several_errors_is_shown_with_a_count(folder):
    message = refusal(folder, changed(BASE, {f"{SPHERE}.radius": "big", "colour": 1, "tau": "long"}))
    assert message.endswith("(and 2 more)")


# ------------------------------------------------------------------------------ hostile files
def alias_bomb(levels=9):
    """YAML anchors each repeating the previous one nine times: 9**levels values once expanded."""
    names = [f"l{k}" for k in range(levels)]
    lines = [f"{names[0]}: &{names[0]} [x, x, x, x, x, x, x, x, x]"]
    lines += [f"{b}: &{b} [{', '.join(['*' + a] * 9)}]" for a, b in itertools.pairwise(names)]
    return "\n".join(lines) + "\n", names[-1]


@pytest.mark.parametrize("field", ["tau", "start", "colour"])
def test_yaml_alias_bomb_is_refused_before_it_is_expanded(folder, field):
    bomb, last = alias_bomb()
    text = "\n".join(f"  {line}" for line in bomb.splitlines())
    message = refusal(folder, text=yaml.safe_dump(BASE) + f"anchors:\n{text}\n{field}: *{last}\n")
    assert "more than 200000 values" in message and "line " in message


@pytest.mark.parametrize(
    "nested", ["[" * 1000 + "]" * 1000, "{a: " * 5000 + "1" + "}" * 5000], ids=["1000 lists", "5000 mappings"]
)
def test_deeply_nested_yaml_is_refused_without_recursing(folder, nested):
    message = refusal(folder, text=yaml.safe_dump(BASE) + f"start: {nested}\n")
    assert "nesting deeper than 32 levels" in message


def test_value_shown_in_an_error_is_cut_without_being_written_out(folder):
    shared = [0.0] * 9
    for _ in range(30):  # 9**30 numbers if written out in full
        shared = [shared] * 9
    from cdmp.scenario import _short

    assert len(_short(shared)) <= 40


def test_unhashable_yaml_key_is_refused(folder):
    assert "cannot be a key" in refusal(folder, text=yaml.safe_dump(BASE) + "? [1, 2]\n: 3\n")


def test_pipe_as_scenario_is_refused_without_blocking(tmp_path):
    os.mkfifo(tmp_path / "scenario.yaml")
    with pytest.raises(ScenarioError, match="is not a regular file"):
        load_scenario(tmp_path / "scenario.yaml")


@pytest.mark.parametrize(
    "file, expected",
    [
        ("/dev/zero", "is not a regular file"),
        (".", "is a folder"),
        ("demo\0.csv", "contains a NUL character"),
    ],
    ids=["device", "folder", "NUL in the name"],
)
def test_demonstration_that_is_not_a_regular_file_is_refused(folder, file, expected):
    assert expected in refusal(folder, changed(BASE, {"demonstration.file": file}))


def test_input_file_beyond_the_size_bound_is_refused(folder, monkeypatch):
    monkeypatch.setattr("cdmp.scenario._files.MAX_FILE_BYTES", 1000)  # where the files are read
    assert "is larger than" in refusal(folder, BASE) and (folder / "demo.csv").stat().st_size > 1000


def test_demonstration_with_more_samples_than_the_bound_is_refused(folder, monkeypatch):
    monkeypatch.setattr("cdmp.scenario._files.MAX_SAMPLES", 20)  # the bound the CSV is read against
    assert "has 30 samples, more than the 20" in refusal(folder, BASE)


def test_inline_demonstration_is_bounded_by_the_yaml_value_count(folder):
    n = 60_000
    points = {"t": [k / n for k in range(n)], "y": [[0.6 * k / n, 0.0, 0.0] for k in range(n)]}
    message = refusal(folder, changed(BASE, {"demonstration": {"points": points}}))
    assert "more than 200000 values" in message


def test_demonstration_of_50000_samples_is_accepted(folder):
    T, Y = min_jerk_demo(START, GOAL, duration=1.0, n=50_000, lift=0.05)
    write_csv(folder / "demo.csv", T, Y)
    assert load(folder, BASE).demonstration[0].shape == (50_000,)


HOSTILE_VALUES = {
    "huge radius": ({f"{SPHERE}.radius": 1e300}, "safe_set.avoid[0].radius must be <= 1e+09"),
    "huge alpha_z": ({"dmp": {"alpha_z": 1e4}}, "dmp.alpha_z = 1e+04 gives the transformation system"),
    "huge beta_z": ({"dmp": {"beta_z": 1e8}}, "dmp.beta_z = 1e+08 gives the transformation system"),
    "overflowing beta_z": ({"dmp": {"beta_z": 1e300}}, "dmp.beta_z must be <= 1e+09"),
    "huge alpha_s": ({"dmp": {"alpha_s": 1000}}, "dmp.alpha_s must be <= 36"),
    "vanishing alpha_z": ({"dmp": {"alpha_z": 1e-300}}, "dmp.alpha_z must be >= 1e-09"),
    "huge tau": ({"tau": 1e7}, "tau must be from 1e-06 to 1e+06 s"),
    "overflowing tau": ({"tau": 1e300}, "tau must be <= 1e+09"),
    "vanishing tau": ({"tau": 1e-300}, "tau must be from 1e-06 to 1e+06 s"),
    "vanishing via tolerance": (
        {"via_points": [dict(VIA, tolerance=1e-300)]},
        "via_points[0].tolerance must be >= ",
    ),
    "vanishing max deviation": ({"max_deviation": 1e-300}, "max_deviation must be >= "),
    "vanishing speed limit": ({"limits": {"max_speed": 1e-300}}, "limits.max_speed must be >= "),
    "vanishing acceleration limit": (
        {"limits": {"max_acceleration": [1.0, 1.0, 1e-300]}},
        "limits.max_acceleration must be >= ",
    ),
    "via point before the start": ({"via_points": [dict(VIA, t=-1.0)]}, "via_points[0].t must be >= 0"),
    "vanishing demonstration": (
        {"demonstration": {"points": {"t": [0, 1e-300, 2e-300, 3e-300], "y": [[0, 0, 0]] * 4}}},
        "the demonstration's duration (tau) must be from 1e-06",
    ),
    "samples closer than rounding": (
        {"demonstration": {"points": {"t": [0, 1e-300, 0.5, 1.0], "y": [[0, 0, 0]] * 4}}},
        "samples 0 and 1 are 1e-300 s apart",
    ),
    "too many shapes": (
        {"safe_set.avoid": [{"type": "sphere", "center": [0.3, 0.3, 0.0], "radius": 0.1}] * 257},
        "safe_set.avoid has more than 256 items",
    ),
    "too many polytope faces": (
        {"safe_set.avoid": [{"type": "polytope", "A": [[1, 0, 0]] * 257, "b": [1] * 257}]},
        "safe_set.avoid[0].A has more than 256 items",
    ),
    "too many via points": ({"via_points": [VIA] * 101}, "via_points has more than 100 items"),
    "too many coordinates": (
        {"demonstration": {"points": {"t": [0, 1, 2, 3], "y": [[0.0] * 17] * 4}}},
        "demonstration.points.y[0] has 17 coordinates; a demonstration has at most 16",
    ),
}


@pytest.mark.parametrize("changes, expected", HOSTILE_VALUES.values(), ids=HOSTILE_VALUES.keys())
def test_values_beyond_what_the_dmp_and_solvers_represent_are_refused_naming_the_field(
    folder, changes, expected
):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # and without a numerical warning on the way
        message = refusal(folder, changed(BASE, changes))
    assert expected in message
