"""Malformed notebook parameters: declared knobs (Param), the older pick() path, the common
parameters of start(), and learning-rate grids. Each hostile value fails naming the
parameter; each benign variant (papermill strings, spaces in paths) is accepted."""

from __future__ import annotations

import math

import pytest

from perceptlab.notebook import Param, Params, check_range, pick, start
from perceptlab.person.lr_grid import check_grid

NAN, INF = float("nan"), float("inf")
DECL = Params(
    Param("epochs", {"tiny": 1, "full": 20}, kind="int", lo=1),
    Param("blank_min", 0.1, kind="float", lo=0, hi=1),
    Param("backbone", "donet", kind="choice", choices=("donet", "resnet18")),
    Param("regressors", ["SVR"], kind="list", choices=("SVR", "GP", "tree")),
    Param("lambdas", [0.5], kind="list", item="float", lo=0, hi=1),
    Param("flip", True, kind="bool"),
    Param("tag", "x", kind="str"),
    Param("weights", "w.pth", kind="path"),
)
ONLY_FULL = Params(Param("only_full", {"full": 3}, kind="int"))

# (id, name, value, profile, words in the message)
BAD = [
    ("float-nan", "blank_min", NAN, "tiny", "finite"),
    ("float-inf", "blank_min", INF, "tiny", "finite"),
    ("float-minus-inf", "blank_min", -INF, "tiny", "finite"),
    ("float-text", "blank_min", "0.1", "tiny", "must be a number"),
    ("float-bool", "blank_min", True, "tiny", "must be a number"),
    ("float-above-hi", "blank_min", 1.5, "tiny", "in [0, 1]"),
    ("int-fraction", "epochs", 2.5, "tiny", "an integer"),
    ("int-bool", "epochs", True, "tiny", "an integer"),
    ("int-nan", "epochs", NAN, "tiny", "an integer"),
    ("int-below-lo", "epochs", 0, "tiny", "in [1, None]"),
    ("choice-unknown", "backbone", "vgg", "tiny", "must be one of"),
    ("list-item-unknown", "regressors", "SVR,XGB", "tiny", "regressors[1]"),
    ("list-characters", "regressors", "S", "tiny", "regressors[0]"),
    ("list-dict", "regressors", {"SVR": 1}, "tiny", "must be a list"),
    ("list-item-range", "lambdas", "0.2,1.5", "tiny", "lambdas[1]"),
    ("list-item-text", "lambdas", "0.2,abc", "tiny", "item 1 must be float"),
    ("list-item-nan", "lambdas", [NAN], "tiny", "finite"),
    ("list-item-nan-text", "lambdas", "nan", "tiny", "finite"),
    ("bool-text", "flip", "yes", "tiny", "True or False"),
    ("bool-int", "flip", 1, "tiny", "True or False"),
    ("str-number", "tag", 5, "tiny", "must be a string"),
    ("path-number", "weights", 3, "tiny", "must be a string"),
    ("no-default", "only_full", None, "tiny", "no default for profile 'tiny'"),
]


@pytest.mark.parametrize("case, name, value, profile, words", BAD, ids=[c[0] for c in BAD])
def test_bad_declared_parameter_names_itself(case, name, value, profile, words):
    decl = ONLY_FULL if name == "only_full" else DECL
    with pytest.raises(ValueError) as exc:
        decl.resolve(profile, {name: value})
    msg = str(exc.value)
    assert repr(name) in msg or f"{name}[" in msg, msg
    assert words in msg, msg


BENIGN = [
    ("list-papermill-string", "regressors", "SVR, GP", ["SVR", "GP"]),
    ("list-one-item-string", "regressors", "GP", ["GP"]),
    ("float-list-string", "lambdas", "0.2,0.9", [0.2, 0.9]),
    ("int-as-float-knob", "blank_min", 1, 1.0),
    ("path-with-spaces", "weights", "my weights/v 1.pth", "my weights/v 1.pth"),
]


@pytest.mark.parametrize("case, name, value, want", BENIGN, ids=[c[0] for c in BENIGN])
def test_benign_parameter_values_accepted(case, name, value, want):
    got = getattr(DECL.resolve("tiny", {name: value}), name)
    assert str(got) == str(want) if name == "weights" else got == want


def test_check_range_rejects_non_finite_before_comparing():
    for v in (NAN, INF, -INF):
        with pytest.raises(ValueError, match="'textured_max' must be finite"):
            check_range("textured_max", v, 0, 1)
    assert math.isclose(check_range("textured_max", 0.5, 0, 1), 0.5)


# --------------------------------------------------------------------------- pick()


PICK = [
    ("list-string-split", "variants", "regularised,manoeuvre", {"tiny": ["regularised"]},
     ["regularised", "manoeuvre"]),
    ("float-list-string", "dual_lambdas", "0.5, 0.9", {"tiny": [0.5], "full": [0.7]}, [0.5, 0.9]),
    ("int-list-string", "sizes", "48,96", {"tiny": [48]}, [48, 96]),
    ("empty-list-default", "compile_models", "donet", {"tiny": [], "full": ["donet"]}, ["donet"]),
    ("string-knob-untouched", "sweep", "small", {"tiny": "none"}, "small"),
    ("mixed-defaults-untouched", "lr_grid", "paper", {"tiny": {"adam": [1e-3]}, "full": "paper"},
     "paper"),
]  # fmt: skip


@pytest.mark.parametrize("case, name, value, defaults, want", PICK, ids=[c[0] for c in PICK])
def test_pick_turns_papermill_strings_into_lists(case, name, value, defaults, want):
    assert pick(name, value, "tiny", **defaults) == want


def test_pick_bad_item_names_the_parameter():
    with pytest.raises(ValueError, match=r"'dual_lambdas' is a list of float, got '0.5,x'"):
        pick("dual_lambdas", "0.5,x", "tiny", tiny=[0.5])


# --------------------------------------------------------------------------- start()


def _start(tmp_path, **kw):
    args = dict(package="fidelity", profile="tiny", data_dir=tmp_path, output_dir=tmp_path / "o")
    args.update(kw)
    return start("99_test", **args)


def test_output_dir_that_is_a_file_names_the_parameter(tmp_path):
    f = tmp_path / "results"
    f.write_text("x")
    with pytest.raises(
        NotADirectoryError, match=rf"parameter 'output_dir': {f}: exists and is not"
    ):
        _start(tmp_path, output_dir=f)
    with pytest.raises(NotADirectoryError, match="its parent .* is a file"):
        _start(tmp_path, output_dir=f / "nb")


def test_data_dir_that_is_a_file_names_the_parameter(tmp_path):
    f = tmp_path / "data.txt"
    f.write_text("x")
    with pytest.raises(NotADirectoryError, match="parameter 'data_dir'"):
        _start(tmp_path, data_dir=f)


@pytest.mark.parametrize(
    "kw, words",
    [
        ({"profile": "huge"}, "'profile' must be one of"),
        ({"device": "gpu"}, "'device' must be one of"),
        ({"seed": -1}, "'seed' must be in"),
        ({"seed": NAN}, "'seed' must be an integer"),
        ({"seed": "7"}, "'seed' must be an integer"),
    ],
    ids=["profile", "device", "seed-negative", "seed-nan", "seed-text"],
)
def test_common_parameters_checked(tmp_path, kw, words):
    with pytest.raises(ValueError, match=words):
        _start(tmp_path, **kw)


def test_output_dir_with_spaces_is_created(tmp_path):
    run = _start(tmp_path, output_dir=tmp_path / "my results" / "nb 01")
    assert run.output_dir.is_dir()


# --------------------------------------------------------------------------- lr grids

GRIDS_BAD = [
    ("json-truncated", '{"adam": [0.001', "invalid JSON grid"),
    ("lr-nan", {"adam": [NAN]}, "not in (0, 1]"),
    ("lr-too-big", {"adam": [2.0]}, "not in (0, 1]"),
    ("optimizer-unknown", {"lbfgs": [0.1]}, "unknown optimizer"),
    ("word", "fast", "'paper'"),
]


@pytest.mark.parametrize("case, grid, words", GRIDS_BAD, ids=[c[0] for c in GRIDS_BAD])
def test_bad_lr_grid_names_the_parameter(case, grid, words):
    with pytest.raises(ValueError, match="parameter 'mt_lr_grid'") as exc:
        check_grid(grid, "mt_lr_grid")
    assert words in str(exc.value)


def test_lr_grid_as_papermill_json_string_is_accepted():
    assert check_grid('{"adam": [0.001], "sgd": 0.1}', "lr_grid") == {
        "adam": (0.001,),
        "sgd": (0.1,),
    }
