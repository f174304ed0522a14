"""benchmarks/gpu_suite.py: its dry run (CPU, tiny sizes) runs every part and writes the
JSON and the summary, so the GPU check cannot rot; a part that hangs is killed at its
timeout (with its children) and the suite goes on; a spent budget skips parts."""

from __future__ import annotations

import importlib.util
import json
import math
import os
import subprocess
import sys
import time
from argparse import Namespace
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "benchmarks" / "gpu_suite.py"


def _suite():
    spec = importlib.util.spec_from_file_location("gpu_suite_under_test", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_dry_run_runs_every_part(tmp_path):
    # a generous budget: this test checks that every part works, not the load of the machine
    # running it (on an idle CPU the dry run takes well under the default 115 s)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, str(SCRIPT), "--dry-run", "--out", str(tmp_path), "--budget-s", "400"],
                          capture_output=True, text=True, timeout=480, cwd=REPO)
    took = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    doc = json.loads((tmp_path / "gpu_suite_dry.json").read_text())
    assert (tmp_path / "gpu_suite_dry.log").stat().st_size > 0
    parts = doc["parts"]
    assert list(parts) == ["env", "tests", "latency_solov2", "latency_se", "train"]
    assert doc["dry_run"] is True and doc["run"]["duration_s"] <= took
    env = parts["env"]
    assert env["status"] == "ok" and env["result"]["import_errors"] == {} and env["result"]["modules_imported"] > 30
    # no CUDA here: every cuda test is collected and skipped, none errors
    tests = parts["tests"]
    assert tests["status"] == "ok", tests
    c = tests["result"]["counts"]
    assert c["skipped"] >= 10 and c["passed"] == c["failed"] == c["error"] == 0
    assert parts["latency_solov2"]["status"] == "ok", parts["latency_solov2"].get("error")
    stages = [r for r in doc["rows"] if r.get("kind") == "stage"]
    seen = {(r["segmenter"], r["precision"], r["stage"]) for r in stages}
    for prec in ("fp32", "bf16"):
        assert ("solov2_tiny (random init)", prec, "segmentation") in seen
        for st in ("point_clouds", "embedding", "association"):
            assert ("tracking on GT masks", prec, st) in seen
    assert ("solov2_tiny_synth (bundled, trained)", "fp32", "segmentation") in seen
    assert all(r["mean_ms"] > 0 and r["n"] >= 1 for r in stages)
    builders = {r["builder"] for r in doc["rows"] if r.get("kind") == "point_clouds"}
    assert builders == {"torch_cpu", "numpy_reference"}
    se = parts["latency_se"]
    if importlib.util.find_spec("motskit.models.spatial_embeddings") is None:
        assert se["status"] == "skipped"
    else:
        assert se["status"] == "ok", se.get("error")
        assert {r["stage"] for r in stages if r["segmenter"].startswith("spatial_embeddings")} == {
            "se_network", "se_clustering"}
    train = parts["train"]
    assert train["status"] == "ok", train.get("error")
    row = next(r for r in doc["rows"] if r.get("kind") == "train")
    assert row["iterations"] >= 1 and math.isfinite(row["final_loss"]) and row["kins_36_epochs_hours"] > 0
    assert "Table 2 layout" in proc.stdout and "gpu_suite summary" in proc.stdout


def test_a_hanging_part_is_killed_and_recorded(tmp_path, monkeypatch):
    """The time-box: a part that never ends is killed with its whole process group at its
    timeout, recorded as 'timeout', and what it wrote before is kept."""
    g = _suite()
    pidfile = tmp_path / "child.pid"
    hang = ("import os, subprocess, sys, time, json; "
            f"open({str(pidfile)!r}, 'w').write(str(subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(120)']).pid)); "
            "json.dump({'status': 'running', 'result': {'rows': [{'kind': 'x', 'v': 1}]}}, open(sys.argv[1], 'w')); "
            "time.sleep(120)")
    monkeypatch.setattr(g, "_part_cmd", lambda name, args, part_json, seconds: [sys.executable, "-c", hang, str(part_json)])
    args = Namespace(dry_run=True, device="cpu")
    t0 = time.perf_counter()
    with open(tmp_path / "log", "w") as log:
        r = g._run_part("env", args, tmp_path, 3.0, log)
    assert time.perf_counter() - t0 < 20
    assert r["status"] == "timeout" and r["returncode"] is None
    assert r["result"]["rows"] == [{"kind": "x", "v": 1}]
    grandchild = int(pidfile.read_text())
    for _ in range(50):  # the grandchild went with the group (it may take a moment to be reaped)
        try:
            os.kill(grandchild, 0)
            with open(f"/proc/{grandchild}/stat") as f:
                if f.read().split()[2] == "Z":  # dead, not yet reaped by init
                    break
        except (ProcessLookupError, FileNotFoundError):
            break
        time.sleep(0.1)
    else:
        pytest.fail("the hanging part's child survived the timeout")


def test_spent_budget_skips_parts_and_still_writes(tmp_path, capsys):
    g = _suite()
    assert g.main(["--dry-run", "--out", str(tmp_path), "--budget-s", "5", "--parts", "env,train"]) == 0
    doc = json.loads((tmp_path / "gpu_suite_dry.json").read_text())
    assert [p["status"] for p in doc["parts"].values()] == ["skipped", "skipped"]
    assert "budget spent" in doc["parts"]["env"]["reason"]
    assert "gpu_suite summary" in capsys.readouterr().out


def test_detection_agreement_matches_by_class_and_iou():
    """fp16/bf16 detections are matched to the fp32 ones of the same class at mask IoU >= 0.9."""
    import numpy as np
    import torch

    from motskit.data.containers import Detections

    g = _suite()

    def det(boxes, classes, scores):
        m = np.zeros((len(boxes), 40, 60), bool)
        for k, (y0, y1, x0, x1) in enumerate(boxes):
            m[k, y0:y1, x0:x1] = True
        return Detections.from_bitmaps(m, np.array(classes), np.array(scores, dtype=np.float32))

    ref = det([(0, 10, 0, 10), (15, 25, 20, 40), (30, 40, 45, 55)], [1, 1, 2], [0.9, 0.8, 0.7])
    low = det([(0, 10, 0, 10), (15, 25, 26, 46), (30, 40, 45, 55)], [1, 1, 1], [0.88, 0.8, 0.7])

    class Fake:
        def __init__(self):
            self.out = [ref, low]

        def predict(self, images, min_score=0.0):
            return [self.out.pop(0)]

    r = g._detection_agreement(Fake(), [np.zeros((40, 60, 3), np.uint8)], torch.device("cpu"), ("fp32", "bf16"))
    assert r["fp32"] == {"detections": [3]}
    # A matches (score 0.9 vs 0.88); B moved by 6 of 20 columns (IoU 0.54); C changed class
    assert r["bf16"]["matched_iou90_of_fp32"] == "1/3"
    assert r["bf16"]["max_score_diff"] == pytest.approx(0.02, abs=1e-6)
