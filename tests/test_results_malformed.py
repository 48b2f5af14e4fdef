"""Malformed results files read back by the report: each names the file (and line)."""

from __future__ import annotations

import pytest
from malformed import assert_names

from perceptlab.io import DataError
from perceptlab.report import load_results, write_report

RESULTS_BAD = [
    ("binary", b"\0\x01", None, "binary"),
    ("truncated", b'{\n "notebook": "03",\n "table": [', 3, "invalid JSON"),
    ("list", b"[]", 1, "expected a JSON object"),
    ("no-table", b'{"notebook": "03"}', None, "lacks the key 'table'"),
    ("nan-literal", b'{"notebook": "03", "table": [], "x": NaN}', None, "NaN is not"),
    ("latin1", b'{"notebook": "\xe9"}', 1, "UTF-8"),
]


@pytest.mark.parametrize("case, body, line, words", RESULTS_BAD, ids=[c[0] for c in RESULTS_BAD])
def test_bad_metrics_json_names_the_file(tmp_path, case, body, line, words):
    p = tmp_path / "03_c" / "metrics.json"
    p.parent.mkdir()
    p.write_bytes(body)
    with pytest.raises(DataError) as exc:
        load_results(tmp_path)
    assert_names(exc.value, p, line, words)


def test_metrics_json_with_bom_and_crlf_reads(tmp_path):
    p = tmp_path / "03_c" / "metrics.json"
    p.parent.mkdir()
    p.write_bytes(b'\xef\xbb\xbf{"notebook": "03_c",\r\n "table": []}\r\n')
    assert load_results(tmp_path)[0]["notebook"] == "03_c"


def test_bad_bench_json_names_the_file(tmp_path):
    (tmp_path / "bench.json").write_bytes(b'{"results": ')
    with pytest.raises(DataError) as exc:
        write_report(tmp_path)
    assert_names(exc.value, tmp_path / "bench.json", 1, "invalid JSON")
