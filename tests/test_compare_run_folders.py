"""compare reads run folders it did not write: a corrupt summary.json (not JSON, not an
object, no key_results, a value that is neither a number nor text, nested too deep, not
UTF-8) is a message naming the file and the fault, exit 2, no traceback, nothing written."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.helpers_cli import GOOD, invoke, no_traceback, run_folder


@pytest.mark.parametrize(("text", "words"), [
    ("{not json", "not valid JSON: Expecting property name enclosed in double quotes at "
                  "line 1 column 2"),
    ("[1, 2]", "a JSON object, not list"),
    ('{"study": "x"}', "no key_results object in it"),
    ('{"key_results": {"a_kw": [1]}}', "key_results.a_kw is not a number or text"),
    ("[" * 100_000, "not valid JSON"),
])
def test_compare_with_a_corrupt_run_folder_names_the_file_and_the_fault(
        tmp_path: Path, text: str, words: str) -> None:
    good = run_folder(tmp_path / "good", GOOD)
    bad = run_folder(tmp_path / "bad", text)
    out = tmp_path / "cmp"
    result = invoke("compare", good, bad, "--out", out)
    assert result.exit_code == 2, result.output
    no_traceback(result)
    flat = " ".join(result.output.split())
    assert "STUDIES" in flat, flat
    assert str(bad / "summary.json") in flat, flat
    assert words in flat, flat
    assert not out.exists()


def test_read_summary_of_a_good_run_folder(tmp_path: Path) -> None:
    from essize.report.document import read_summary

    folder = run_folder(tmp_path / "good", GOOD)
    assert read_summary(folder)["key_results"] == {"regenerated_mwh_per_year": 10.0,
                                                   "best": "ess"}


def test_compare_with_a_summary_that_is_not_utf8(tmp_path: Path) -> None:
    good = run_folder(tmp_path / "good", GOOD)
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "summary.json").write_bytes(b'{"key_results": "\xff"}')
    result = invoke("compare", good, bad)
    assert result.exit_code == 2, result.output
    no_traceback(result)
    assert "not UTF-8 text" in result.output
