"""README.md's "Measured so far" table is exactly what benchmarks/report.py makes of the
committed JSON files; a changed number on either side fails."""

from __future__ import annotations

import importlib.util
import json
import shutil
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def report():
    spec = importlib.util.spec_from_file_location("_motskit_bench_report", REPO / "benchmarks" / "report.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def test_readme_table_matches_json(report):
    diff = report.check()
    assert not diff, "README.md's table differs from benchmarks/results/*.json; run " \
                     "`python benchmarks/report.py` and commit both:\n" + "\n".join(diff)


def test_every_row_names_a_committed_file(report):
    files = {r.file for r in report.ROWS}
    assert files and all((report.RESULTS / f).is_file() for f in files)
    rendered = report.render()
    for f in files:
        assert f"benchmarks/results/{f}" in rendered


def test_a_changed_number_is_caught(report, tmp_path):
    res = tmp_path / "results"
    shutil.copytree(report.RESULTS, res, ignore=shutil.ignore_patterns("*.txt", "tuning"))
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n\n{report.BEGIN}\n{report.render(results=res)}\n{report.END}\n\nafter\n")
    assert report.check(readme, results=res) == []
    # edit a number in a JSON file that a row reads
    row = report.ROWS[0]
    doc = json.loads((res / row.file).read_text())
    path = next(f for f in row.fields.values() if isinstance(f, tuple))
    cur = doc
    for step in path[:-1]:
        cur = report.get(cur, (step,))
    last = path[-1]
    cur[last] = cur[last] * 3 + 1 if isinstance(cur[last], (int, float)) else str(cur[last]) + "x"
    (res / row.file).write_text(json.dumps(doc))
    assert report.check(readme, results=res)
    # and the hand edit of a README number
    report.write(readme, results=res)
    assert report.check(readme, results=res) == []
    readme.write_text(readme.read_text().replace("|", "| 1", 1))
    assert report.check(readme, results=res)


def test_missing_field_is_an_error_naming_the_row(report, tmp_path):
    (tmp_path / "x.json").write_text(json.dumps({"rows": [{"name": "a", "v": 1.5}]}))
    ok = report.Row(what="w {v:.1f}", file="x.json", motskit="{v:.2f}", reference="-",
                    fields={"v": ("rows", report.Pick("name", "a"), "v")})
    assert report.render([ok], tmp_path).splitlines()[-1] == "| w 1.5 | 1.50 | - | `benchmarks/results/x.json` |"
    bad = report.Row(what="w", file="x.json", motskit="{v}", reference="-", fields={"v": ("rows", 0, "nope")})
    with pytest.raises(report.ReportError, match="nope"):
        report.render([bad], tmp_path)
    with pytest.raises(report.ReportError, match="not found"):
        report.render([report.Row(what="w", file="y.json", motskit="", reference="")], tmp_path)
