"""evaluate / load_for_eval / EvalReport behaviour and the `motskit eval` command."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from motskit.cli.main import main
from motskit.data.containers import Detections, Sequence
from motskit.data.errors import MOTSFormatError
from motskit.data.kitti_mots import write_seqmap
from motskit.eval import evaluate, load_for_eval


@pytest.fixture
def small_case(builder):
    """Two sequences at 20x40: '0000' (5 frames, a car and a pedestrian), '0001' (3 frames)."""
    g = builder(20, 40).seq("0000", 5).seq("0001", 3)
    r = builder(20, 40).seq("0000", 5).seq("0001", 3)
    for t in range(5):
        g.add("0000", t, 1001, 1, 0, 0, 10, 10)
        g.add("0000", t, 2001, 2, 20, 0, 24, 15)
        r.add("0000", t, 1, 1, 0, 0, 10, 10)
        if t != 3:
            r.add("0000", t, 2, 2, 20, 0, 24, 15)
    for t in range(3):
        g.add("0001", t, 1001, 1, 5, 5, 15, 15)
        r.add("0001", t, 1 if t == 0 else 4, 1, 5, 5, 15, 15)
    return g.sequences(), r.sequences()


def write_tree(tmp_path, gt, res, writer, images=True):
    """KITTI MOTS root (instances_txt/ + training/image_02/<seq>/ frames) and a results dir."""
    root = tmp_path / "kitti"
    writer(root / "instances_txt", gt)
    if images:
        for name, s in gt.items():
            d = root / "training" / "image_02" / name
            d.mkdir(parents=True)
            for t in range(s.num_frames):
                cv2.imwrite(str(d / f"{t:06d}.png"), np.zeros((s.height, s.width, 3), np.uint8))
    return root, writer(tmp_path / "res", res)


def test_report_contents(small_case):
    gt, res = small_case
    rep = evaluate(gt, res)
    car, ped = rep.combined["car"], rep.combined["pedestrian"]
    # car: 8 TP, one id switch in 0001 (1 -> 4, no gap); ped: 4 of 5 frames, the miss is a
    # frame without pedestrian output, which TrackEval skips: no fragment
    assert (car["TP"], car["FP"], car["FN"], car["IDS"]) == (8, 0, 0, 1)
    assert (ped["TP"], ped["FN"], ped["Frag"]) == (4, 1, 0)
    assert car["MOTSA"] == pytest.approx(7 / 8) and ped["MOTSA"] == pytest.approx(4 / 5)
    assert rep.mean["MOTSA"] == pytest.approx((7 / 8 + 4 / 5) / 2)
    assert rep.mean["TP"] == 12
    assert rep.per_sequence["0001"]["car"]["IDS"] == 1 and rep.per_sequence["0000"]["car"]["IDS"] == 0
    doc = json.loads(json.dumps(rep.to_json()))
    assert doc["combined"]["car"]["TP"] == 8 and len(doc["hota_per_alpha"]["car"]["HOTA"]) == 19
    table = rep.format_table()
    assert table.splitlines()[0].split()[:4] == ["class", "sMOTSA", "MOTSA", "MOTSP"]
    assert [ln.split()[0] for ln in table.splitlines()[2:]] == ["car", "pedestrian", "mean"]
    assert "87.50" in table  # car MOTSA in percent


def test_single_class(small_case):
    gt, res = small_case
    rep = evaluate(gt, res, classes=("pedestrian",))
    assert rep.classes == ("pedestrian",) and rep.mean["TP"] == 4


def test_evaluate_input_errors(small_case):
    gt, res = small_case
    with pytest.raises(ValueError, match="0001"):
        evaluate(gt, {"0000": res["0000"]})
    with pytest.raises(ValueError, match="unknown class"):
        evaluate(gt, res, classes=("bicycle",))
    bad = dict(res)
    bad["0000"] = Sequence("0000", 20, 40, {**res["0000"].frames, 7: res["0000"].frames[0]}, 5)
    with pytest.raises(ValueError, match="frame 7"):
        evaluate(gt, bad)
    m = np.zeros((2, 20, 40), bool)
    m[0, :5, :5] = m[1, 3:8, 3:8] = True  # overlapping
    bad["0000"] = Sequence("0000", 20, 40, {0: Detections.from_bitmaps(m, [1, 1], ids=[1, 2])}, 5)
    with pytest.raises(ValueError, match="sequence 0000, frame 0.*overlap"):
        evaluate(gt, bad)
    m[1] = False
    m[1, 10:12, 10:12] = True
    bad["0000"] = Sequence("0000", 20, 40, {0: Detections.from_bitmaps(m, [1, 2], ids=[3, 3])}, 5)
    with pytest.raises(ValueError, match="frame 0.*id more than once"):
        evaluate(gt, bad)
    bad["0000"] = Sequence("0000", 20, 40, {0: Detections.from_bitmaps(m, [1, 2])}, 5)  # ids -1
    with pytest.raises(ValueError, match="without track ids"):
        evaluate(gt, bad)
    small = Detections.from_bitmaps(np.ones((1, 10, 10), bool), [1], ids=[1])
    bad["0000"] = Sequence("0000", 10, 10, {0: small}, 5)
    with pytest.raises(ValueError, match="size 10x10 differs"):
        evaluate(gt, bad)


def test_load_for_eval_dataset_root(small_case, tmp_path, writer):
    gt, res = small_case
    root, rdir = write_tree(tmp_path, gt, res, writer)
    g2, r2 = load_for_eval(root, rdir)  # root holding instances_txt/, lengths from images
    assert {s: g2[s].num_frames for s in g2} == {"0000": 5, "0001": 3}
    g3, r3 = load_for_eval(root / "instances_txt", rdir)  # the txt folder itself
    assert g3["0000"].num_frames == 5
    assert evaluate(g2, r2).combined == evaluate(gt, res).combined


def test_load_for_eval_seqmap_and_lengths(small_case, tmp_path, writer):
    gt, res = small_case
    gdir, rdir = writer(tmp_path / "gt", gt), writer(tmp_path / "res", res)
    sm = tmp_path / "val.seqmap"
    write_seqmap(sm, {"0000": 8})
    g, r = load_for_eval(gdir, rdir, seqmap=sm)
    assert list(g) == ["0000"] and g["0000"].num_frames == 8
    write_seqmap(sm, {"0000": 4})
    with pytest.raises(MOTSFormatError, match=r"0000\.txt, line \d+, frame 4: frame index 4 beyond"):
        load_for_eval(gdir, rdir, seqmap=sm)
    # no seqmap and no images: the last frame seen + 1
    g, r = load_for_eval(gdir, rdir)
    assert g["0001"].num_frames == 3


def test_load_for_eval_missing_and_empty_results(small_case, tmp_path, writer):
    gt, res = small_case
    gdir, rdir = writer(tmp_path / "gt", gt), writer(tmp_path / "res", res)
    (rdir / "0001.txt").unlink()
    with pytest.raises(MOTSFormatError, match="no result file for sequence 0001"):
        load_for_eval(gdir, rdir)
    (rdir / "0001.txt").write_text("")  # empty: no output, all FN
    rep = evaluate(*load_for_eval(gdir, rdir))
    assert rep.per_sequence["0001"]["car"]["FN"] == 3 and rep.per_sequence["0001"]["car"]["ML"] == 1


def test_load_for_eval_size_mismatch(small_case, tmp_path, writer):
    gt, res = small_case
    gdir, rdir = writer(tmp_path / "gt", gt), writer(tmp_path / "res", res)
    lines = (rdir / "0000.txt").read_text().splitlines()
    f = lines[2].split(" ")
    f[3] = "21"
    lines[2] = " ".join(f)
    (rdir / "0000.txt").write_text("\n".join(lines) + "\n")
    with pytest.raises(MOTSFormatError, match=r"0000\.txt, line 3, frame 1: image size 21x40 differs"):
        load_for_eval(gdir, rdir)


def test_cli_perfect_scores_and_json(small_case, tmp_path, writer, capsys):
    gt, _ = small_case
    root, _ = write_tree(tmp_path, gt, gt, writer)
    out = tmp_path / "m" / "metrics.json"
    rc = main(["eval", "--gt", str(root / "instances_txt"), "--results", str(root / "instances_txt"),
               "--json", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    rows = {ln.split()[0]: ln.split() for ln in text.splitlines() if ln.split() and ln.split()[0] in
            ("car", "pedestrian", "mean")}
    assert set(rows) == {"car", "pedestrian", "mean"}
    assert rows["car"][1:4] == ["100.00", "100.00", "100.00"]
    doc = json.loads(out.read_text())
    assert doc["combined"]["car"]["sMOTSA"] == 1.0 and doc["mean"]["HOTA"] == 1.0
    assert doc["combined"]["pedestrian"]["TP"] == 5 and doc["run"]["classes"] == ["car", "pedestrian"]
    rec = json.loads((out.parent / "metrics.run.json").read_text())  # run record next to the output
    assert rec["config"]["gt"] == str(root / "instances_txt") and "numpy" in rec["versions"]


def test_cli_matches_evaluate(small_case, tmp_path, writer, capsys):
    gt, res = small_case
    root, rdir = write_tree(tmp_path, gt, res, writer)
    sm = tmp_path / "s.seqmap"
    write_seqmap(sm, {"0000": 5, "0001": 3})
    out = tmp_path / "metrics.json"
    assert main(["eval", "--gt", str(root), "--results", str(rdir), "--seqmap", str(sm),
                 "--classes", "car", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    ref = evaluate(gt, res, classes=("car",))
    assert doc["combined"]["car"] == ref.combined["car"]
    assert list(doc["combined"]) == ["car"]


def test_cli_errors(small_case, tmp_path, writer, capsys):
    gt, res = small_case
    gdir, rdir = writer(tmp_path / "gt", gt), writer(tmp_path / "res", res)
    (rdir / "0001.txt").unlink()
    assert main(["eval", "--gt", str(gdir), "--results", str(rdir)]) == 1
    assert "no result file for sequence 0001" in capsys.readouterr().err
    (rdir / "0001.txt").write_text("0 1 1 20 40\n")
    assert main(["eval", "--gt", str(gdir), "--results", str(rdir)]) == 1
    err = capsys.readouterr().err
    assert "0001.txt, line 1" in err and "expected 6 or 7" in err
    (rdir / "0001.txt").write_text("")
    assert main(["eval", "--gt", str(gdir), "--results", str(rdir), "--classes", "truck"]) == 1
    assert "unknown class" in capsys.readouterr().err
    assert main(["eval", "--gt", str(tmp_path / "nope"), "--results", str(rdir)]) == 1
    assert "GT folder not found" in capsys.readouterr().err
