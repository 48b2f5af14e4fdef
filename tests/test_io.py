"""perceptlab.io: DataError, atomic writes, the read policy and the cache helpers."""

import json
import os
import pickle
import re
import stat
import subprocess
import sys
import time
import zipfile

import pytest

from perceptlab.io import (
    CacheWarning,
    DataError,
    MissingFileError,
    _umask,
    background_writes,
    cached_dir,
    clean_stale_temporaries,
    discard_cache,
    ensure_dir,
    read_json,
    read_text,
    save_with,
    write_bytes,
    write_json,
    write_text,
)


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


# --------------------------------------------------------------------------- atomic writes


def test_written_files_get_the_umask_mode_not_0600(tmp_path):
    old = os.umask(0o022)
    try:
        p = write_text(tmp_path / "metrics.json", "{}")
        assert stat.S_IMODE(p.stat().st_mode) == 0o644
        os.umask(0o077)
        q = write_text(tmp_path / "private.json", "{}")
        assert stat.S_IMODE(q.stat().st_mode) == 0o600
    finally:
        os.umask(old)


def test_write_fsyncs_before_the_rename(tmp_path, monkeypatch):
    calls = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: calls.append(fd) or real(fd))
    write_text(tmp_path / "a.txt", "x")
    assert len(calls) >= 1
    calls.clear()
    write_text(tmp_path / ".t.build-1-abc" / "frame.txt", "x")  # inside a cache build
    assert calls == []


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_stale_temporaries_are_removed_at_the_next_write(tmp_path):
    dead = tmp_path / f".metrics.{_dead_pid()}.abcd_123.tmp.json"
    live = tmp_path / f".metrics.{os.getpid()}.zzzzzzzz.tmp.json"
    legacy_old = tmp_path / ".metrics.k2j4h5g6.tmp.json"
    legacy_new = tmp_path / ".metrics.q1w2e3r4.tmp.json"
    other = tmp_path / ".metrics.foo.12345678.tmp.json"  # another file's (metrics.foo.json)
    for p in (dead, live, legacy_old, legacy_new, other):
        p.write_text("partial")
    os.utime(legacy_old, (time.time() - 7200, time.time() - 7200))
    write_json(tmp_path / "metrics.json", {"a": 1})
    assert not dead.exists() and not legacy_old.exists()
    assert live.exists() and legacy_new.exists() and other.exists()
    assert json.loads((tmp_path / "metrics.json").read_text()) == {"a": 1}


def test_a_folder_is_scanned_for_leftovers_once_per_process(tmp_path, monkeypatch):
    calls = []
    real = os.scandir
    monkeypatch.setattr(os, "scandir", lambda p: calls.append(p) or real(p))
    for i in range(20):
        write_text(tmp_path / f"frame_{i:03d}.txt", "x")
    assert len(calls) == 1
    dead = tmp_path / f".frame_000.{_dead_pid()}.abcdefgh.tmp.txt"
    dead.write_text("partial")
    assert clean_stale_temporaries(tmp_path, again=True) == [dead]


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    p = write_text(tmp_path / "r.txt", "old")

    def boom(tmp):
        tmp.write_text("half")
        raise RuntimeError("killed")

    with pytest.raises(RuntimeError):
        save_with(p, boom)
    assert p.read_text() == "old"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["r.txt"]


def test_output_folder_that_is_a_file_is_a_clear_error(tmp_path):
    f = tmp_path / "results"
    f.write_text("i am a file")
    with pytest.raises(NotADirectoryError, match=rf"{f}: exists and is not a folder"):
        write_json(f / "metrics.json", {})
    with pytest.raises(
        NotADirectoryError, match=r"parameter 'output_dir' .*its parent .* is a file"
    ):
        ensure_dir(f / "sub", "parameter 'output_dir'")


def test_writing_over_a_folder_is_a_clear_error(tmp_path):
    (tmp_path / "fig.png").mkdir()
    with pytest.raises(IsADirectoryError, match="fig.png: is a folder"):
        write_bytes(tmp_path / "fig.png", b"x")


# --------------------------------------------------------------------------- reading


def test_read_text_policy(tmp_path):
    p = tmp_path / "with space" / "a.txt"
    p.parent.mkdir()
    p.write_bytes(b"\xef\xbb\xbf# comment\r\n1 2\r\n")
    assert read_text(p).splitlines() == ["# comment", "1 2"]
    p.write_bytes(b"ok\nok\n\xff\xfe bad\n")
    with pytest.raises(DataError, match=rf"^{re.escape(str(p))}:3: not UTF-8 text"):
        read_text(p)
    p.write_bytes(b"\x89PNG\r\n\x1a\n\0\0\0")
    with pytest.raises(DataError, match=r"a.txt: binary file, expected UTF-8 text \(a list\)"):
        read_text(p, "a list")
    with pytest.raises(MissingFileError, match=r"missing.txt: file not found"):
        read_text(tmp_path / "missing.txt")
    with pytest.raises(FileNotFoundError):
        read_text(tmp_path / "missing.txt")
    with pytest.raises(DataError, match=r"with space: is a folder"):
        read_text(p.parent)


def test_read_json_names_the_line(tmp_path):
    p = tmp_path / "c.json"
    p.write_text('{\n  "fx": 1,\n  "fy": ,\n}')
    with pytest.raises(DataError, match=r"c.json:3: invalid JSON"):
        read_json(p)
    p.write_text('{"fx": NaN}')
    with pytest.raises(DataError, match=r"c.json: invalid JSON: NaN is not a JSON number"):
        read_json(p)
    p.write_bytes(b'\xef\xbb\xbf{"fx": 1}\r\n')
    assert read_json(p) == {"fx": 1}


# --------------------------------------------------------------------------- caches


def _builder(log, text="v"):
    def build(tmp):
        log.append(tmp)
        (tmp / "data.txt").write_text(text)

    return build


def test_cached_dir_builds_reuses_and_rebuilds_on_a_key_change(tmp_path):
    log = []
    d = tmp_path / "twin"
    assert cached_dir(d, {"n": 1}, _builder(log, "one")) is True
    assert (d / "data.txt").read_text() == "one"
    assert json.loads((d / "cache_key.json").read_text()) == {"n": 1}
    assert cached_dir(d, {"n": 1}, _builder(log, "two")) is False
    assert cached_dir(d, {"n": (1, 2)}, _builder(log, "three")) is True
    assert cached_dir(d, {"n": [1, 2]}, _builder(log, "four")) is False  # JSON-equal key
    assert (d / "data.txt").read_text() == "three"
    assert len(log) == 2 and all(".twin.build-" in p.name for p in log)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["twin"]
    assert stat.S_IMODE(d.stat().st_mode) == 0o777 & ~_umask()


def test_cached_dir_failed_build_keeps_the_old_folder(tmp_path):
    d = tmp_path / "twin"
    cached_dir(d, 1, _builder([], "old"))

    def boom(tmp):
        (tmp / "data.txt").write_text("half")
        raise RuntimeError("killed")

    with pytest.raises(RuntimeError):
        cached_dir(d, 2, boom)
    assert (d / "data.txt").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["twin"]


def test_cached_dir_corrupt_entries_are_rebuilt_with_a_warning(tmp_path):
    d = tmp_path / "twin"
    cached_dir(d, 1, _builder([], "a"), stamp="twin_config.json")
    (d / "twin_config.json").write_bytes(b'{"trunc')
    with pytest.warns(CacheWarning, match=r"twin_config.json: unreadable cache key"):
        assert cached_dir(d, 1, _builder([], "b"), stamp="twin_config.json")
    assert (d / "data.txt").read_text() == "b"

    def check(p):
        if (p / "data.txt").read_text() != "b":
            raise ValueError("wrong contents")

    (d / "data.txt").write_text("x")
    with pytest.warns(CacheWarning, match=r"twin: corrupt cache \(ValueError: wrong contents\)"):
        assert cached_dir(d, 1, _builder([], "b"), stamp="twin_config.json", check=check)
    assert not cached_dir(d, 1, _builder([], "c"), stamp="twin_config.json", check=check)
    with pytest.warns(CacheWarning, match="fail the check"):
        assert cached_dir(d, 1, _builder([], "c"), stamp="twin_config.json", check=lambda p: False)


def test_cached_dir_recovers_from_a_crashed_swap_and_cleans_leftovers(tmp_path):
    d = tmp_path / "twin"
    cached_dir(d, 1, _builder([], "a"))
    d.rename(tmp_path / ".twin.old")  # killed between the two renames
    (tmp_path / ".twin.build-999-xyz").mkdir()  # a crashed build
    assert cached_dir(d, 1, _builder([], "b")) is False
    assert (d / "data.txt").read_text() == "a"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["twin"]


def test_cached_dir_without_key_always_rebuilds(tmp_path):
    log = []
    cached_dir(tmp_path / "stubs", None, _builder(log))
    cached_dir(tmp_path / "stubs", None, _builder(log))
    assert len(log) == 2 and not (tmp_path / "stubs" / "cache_key.json").exists()


def test_cached_dir_over_a_file_is_a_clear_error(tmp_path):
    (tmp_path / "twin").write_text("x")
    with pytest.raises(NotADirectoryError, match="twin: exists and is not a folder"):
        cached_dir(tmp_path / "twin", 1, _builder([]))


def test_discard_cache_warns_naming_the_file_and_deletes_it(tmp_path):
    p = tmp_path / "inputs.npz"
    p.write_bytes(b"PK\x03\x04trunc")
    with pytest.warns(CacheWarning, match=rf"{p}: unreadable cache \(BadZipFile: bad\)"):
        discard_cache(p, zipfile.BadZipFile("bad"))
    assert not p.exists()


def test_cached_dir_through_a_symlink_rebuilds_the_target(tmp_path):
    big = tmp_path / "big disk" / "twin"
    cached_dir(big, 1, _builder([], "a"))
    link = tmp_path / "data" / "twin"
    link.parent.mkdir()
    link.symlink_to(big, target_is_directory=True)
    assert cached_dir(link, 2, _builder([], "b")) is True
    assert link.is_symlink() and (big / "data.txt").read_text() == "b"
    assert sorted(p.name for p in big.parent.iterdir()) == ["twin"]
    assert sorted(p.name for p in link.parent.iterdir()) == ["twin"]


def test_background_writes_run_in_order_off_the_calling_thread():
    import threading

    done = []
    with background_writes(max_pending=2) as submit:
        for i in range(7):
            submit(lambda k: done.append((k, threading.current_thread().name)), i)
    assert [k for k, _ in done] == list(range(7))  # all finished when the block ends
    assert all(name.startswith("perceptlab-writer") for _, name in done)


def test_background_writes_reraise_the_first_failed_write(tmp_path):
    def write(name):
        if name == "b":
            raise OSError(f"disk full writing {name}")
        (tmp_path / name).write_text(name)

    with pytest.raises(OSError, match="disk full writing b"):
        with background_writes() as submit:
            for name in "abc":
                submit(write, name)
    assert (tmp_path / "a").read_text() == "a"
    with pytest.raises(ValueError, match="max_pending must be >= 1"):
        with background_writes(max_pending=0):
            pass
