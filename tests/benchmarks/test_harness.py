"""benchmarks/_harness.py: interleaving order, statistics, the result file's shape."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _harness():
    spec = importlib.util.spec_from_file_location("_harness", REPO / "benchmarks" / "_harness.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["_harness"] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def test_interleaved_rotates_order_and_counts():
    H = _harness()
    calls = []
    fns = {k: (lambda k=k: calls.append(k)) for k in "abc"}
    t = H.interleaved(fns, repeats=3, warmup=1)
    assert calls[:3] == ["a", "b", "c"]  # warm-up
    assert calls[3:] == ["a", "b", "c", "b", "c", "a", "c", "a", "b"]
    s = t.summary()
    assert set(s) == {"a", "b", "c"} and s["a"]["wall_ms"]["n"] == 3 and s["a"]["cpu_ms"]["n"] == 3
    assert s["a"]["wall_ms"]["min"] <= s["a"]["wall_ms"]["median"]
    assert t.summary("s")["a"]["wall_s"]["min"] * 1e3 == s["a"]["wall_ms"]["min"]


def test_stats_and_ratio():
    H = _harness()
    assert H.stats([3.0, 1.0, 2.0, 10.0]) == {"min": 1.0, "median": 2.5, "mean": 4.0, "n": 4}
    t = H.Timings(wall={"ref": [0.4, 0.2, 0.3], "new": [0.1, 0.05, 0.2]}, cpu={"ref": [0.1] * 3, "new": [0.1] * 3})
    assert abs(t.ratio("ref", "new", "min") - 4.0) < 1e-12
    assert abs(t.ratio("ref", "new", "median") - 3.0) < 1e-12


def test_write_result_shape(tmp_path):
    import numpy as np

    H = _harness()
    run = H.record({"repeats": 3, "path": tmp_path}, seed=7)
    assert run["seed"] == 7 and run["config"]["path"] == str(tmp_path)
    assert run["machine"]["cpu_model"] and run["machine"]["cpus"] >= 1
    assert "commit" in run["git"] and "versions" in run
    p = H.write_result("demo", [{"x": np.float64(1.5), "n": np.int64(3), "v": np.arange(2)}], run,
                       extra={"note": "n"}, out_dir=tmp_path)
    doc = json.loads(p.read_text())
    assert doc["rows"] == [{"x": 1.5, "n": 3, "v": [0, 1]}] and doc["note"] == "n"
    assert "_t0" not in doc["run"] and "duration_s" in doc["run"] and "load_average_end" in doc["run"]
    assert not list(tmp_path.glob("*.tmp"))


def test_table():
    H = _harness()
    out = H.table(["a", "b"], [["x", 1.2345], ["y", None]], digits=1)
    assert out.splitlines() == ["| a | b |", "|---|---|", "| x | 1.2 |", "| y | - |"]
