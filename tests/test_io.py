"""perceptlab.io: the DataError type."""

import pickle

import pytest

from perceptlab.io import DataError


@pytest.mark.parametrize(
    "args, kw, text",
    [
        (("a/b.txt", 3, "expected 8 columns"), {}, "a/b.txt:3: expected 8 columns"),
        (("a/b.txt", None, "file not found"), {}, "a/b.txt: file not found"),
        (
            ("cam.json", None, "must be > 0, got -1"),
            {"key": "fx"},
            "cam.json: fx: must be > 0, got -1",
        ),
        (("cam.json", 7, "not finite"), {"key": "K"}, "cam.json:7: K: not finite"),
        ((None, None, "must be a float"), {"key": "lr"}, "lr: must be a float"),
    ],
)
def test_data_error_text(args, kw, text):
    err = DataError(*args, **kw)
    assert str(err) == text
    assert err.args == (text,)
    assert isinstance(err, ValueError)


def test_data_error_fields_and_pickle(tmp_path):
    p = tmp_path / "with space" / "x.json"
    err = DataError(p, 2, "bad", key="R")
    assert (err.path, err.line, err.key, err.message) == (p, 2, "R", "bad")
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is DataError and str(back) == str(err) and back.key == "R"


class _SubError(DataError):
    pass


def test_data_error_subclass_keeps_type_through_pickle():
    err = _SubError("f.txt", 1, "m")
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is _SubError and str(back) == "f.txt:1: m"


def test_data_error_is_caught_as_value_error():
    with pytest.raises(ValueError, match=r"^x\.txt:1: boom$"):
        raise DataError("x.txt", 1, "boom")
