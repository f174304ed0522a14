"""Synthetic KITTI MOTS generator: layout, GT validity, determinism and scene properties."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from motskit.cli.main import main
from motskit.config import load
from motskit.data.kitti_mots import KittiMOTSLayout, read_png_sequence, read_seqmap, read_txt
from motskit.data.synth import SynthConfig, generate

W, H, F, NSEQ = 320, 96, 40, 3


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth") / "d"
    generate(out, SynthConfig(width=W, height=H, frames=F, sequences=NSEQ, seed=1), progress=False)
    return out


@pytest.fixture(scope="module")
def gt(data):
    lay = KittiMOTSLayout(data)
    return {s: lay.load_gt(s) for s in lay.sequences()}


def _tracks(seq):
    """id -> {frame: (class, box, area)} over the sequence (ignore region excluded)."""
    out: dict[int, dict] = {}
    for t, det in seq.frames.items():
        for k in range(len(det)):
            if det.classes[k] == 10:
                continue
            out.setdefault(int(det.ids[k]), {})[t] = (int(det.classes[k]), det.boxes[k], int(det.areas[k]))
    return out


def test_layout_and_validated_load(data, gt):
    lay = KittiMOTSLayout(data)
    assert lay.sequences() == ["0000", "0001", "0002"]
    for s in lay.sequences():
        assert lay.num_frames(s) == F
        assert len(list((data / "instances" / s).glob("*.png"))) == F
        assert (data / "training" / "image_02" / s / f"{F - 1:06d}.png").exists()
        seq = read_txt(data / "instances_txt" / f"{s}.txt", num_frames=F, validate=True)
        assert (seq.height, seq.width) == (H, W)
        assert sum(len(d) for d in seq.frames.values()) > 50
    assert read_seqmap(data / "fulltrain.seqmap") == {s: F for s in lay.sequences()}
    assert read_seqmap(data / "train.seqmap") == {"0000": F, "0001": F}
    assert read_seqmap(data / "val.seqmap") == {"0002": F}
    rec = json.loads((data / "run.json").read_text())
    assert rec["seed"] == 1 and rec["config"]["width"] == W


def test_image_size_and_png_types(data):
    lay = KittiMOTSLayout(data)
    for s in lay.sequences():
        for t in (0, F - 1):
            img = cv2.imread(str(lay.image_path(s, t)), cv2.IMREAD_UNCHANGED)
            assert img.shape == (H, W, 3) and img.dtype == np.uint8
            ins = cv2.imread(str(data / "instances" / s / f"{t:06d}.png"), cv2.IMREAD_UNCHANGED)
            assert ins.shape == (H, W) and ins.dtype == np.uint16


def test_txt_and_png_agree_pixel_for_pixel(data, gt):
    for s, seq in gt.items():
        png = read_png_sequence(data / "instances" / s)
        for t in range(F):
            a, b = seq.frame(t), png.frame(t)
            assert sorted(a.ids.tolist()) == sorted(b.ids.tolist()), (s, t)
            ia, ib = np.argsort(a.ids), np.argsort(b.ids)
            assert np.array_equal(a.get_bitmaps()[ia], b.get_bitmaps()[ib]), (s, t)
            assert np.array_equal(a.classes[ia], b.classes[ib])


def test_ids_kitti_style_and_disjoint(gt):
    for s, seq in gt.items():
        first_seen = {}
        for t in sorted(seq.frames):
            det = seq.frames[t]
            bm = det.get_bitmaps()
            assert bm.sum(axis=0).max() <= 1, (s, t)  # disjoint
            assert len(set(det.ids.tolist())) == len(det)
            for i, c in zip(det.ids.tolist(), det.classes.tolist()):
                if c == 10:
                    assert i == 10000
                else:
                    assert c in (1, 2) and i // 1000 == c and i % 1000 >= 1
                    first_seen.setdefault(i, t)
        # ids are numbered per class in order of first appearance (so never reused)
        for c in (1, 2):
            ids = sorted((t, i) for i, t in first_seen.items() if i // 1000 == c)
            ns = [i % 1000 for t, i in ids]
            assert ns == sorted(ns) and ns == list(range(1, len(ns) + 1)), (s, c)


def test_perspective_lower_is_larger(gt):
    hs, ys = [], []
    for seq in gt.values():
        for tr in _tracks(seq).values():
            for c, box, area in tr.values():
                x0, y0, x1, y1 = box
                if x0 > 0 and x1 < W and y1 < H and area > 20:
                    hs.append(y1 - y0)
                    ys.append(y1)
    assert len(hs) > 100
    assert np.corrcoef(hs, ys)[0, 1] > 0.5


def test_class_silhouettes_differ(gt):
    asp = {1: [], 2: []}
    for seq in gt.values():
        for tr in _tracks(seq).values():
            for c, box, area in tr.values():
                x0, y0, x1, y1 = box
                if x0 > 0 and x1 < W and y1 < H and area > 30:
                    asp[c].append((x1 - x0) / (y1 - y0))
    assert len(asp[1]) > 30 and len(asp[2]) > 30
    assert np.mean(asp[1]) > 1.2 and np.mean(asp[2]) < 0.7
    assert np.mean(asp[1]) > 2.5 * np.mean(asp[2])


def test_objects_enter_and_leave(gt):
    entered = left = 0
    for seq in gt.values():
        for tr in _tracks(seq).values():
            t0, t1 = min(tr), max(tr)
            x0, y0, x1, y1 = tr[t0][1]
            if t0 > 0 and (x0 == 0 or x1 == W or y1 == H):
                entered += 1
            x0, y0, x1, y1 = tr[t1][1]
            if t1 < F - 1 and (x0 == 0 or x1 == W or y1 == H):
                left += 1
    assert entered >= 2 and left >= 2


def test_occlusion_then_return(data, gt):
    """Scripted passes behind static occluders: present, absent while hidden, present again."""
    events = json.loads((data / "events.json").read_text())
    n_events = returns = 0
    for s, seq in gt.items():
        tracks = _tracks(seq)
        for e in events[s]:
            if e["type"] != "occlusion" or e["id"] is None:
                continue
            n_events += 1
            tr = tracks[e["id"]]
            a, b = e["hidden_frames"]
            if min(tr) < a and max(tr) > b and not any(a <= t <= b for t in tr):
                returns += 1
                ga, gb = e["observed_gap"]  # the recorded gap matches the GT
                assert ga <= a and gb >= b and ga - 1 in tr and gb + 1 in tr
                assert not any(ga <= t <= gb for t in tr)
    assert n_events >= 2
    assert returns >= 1 and returns >= 0.6 * n_events


def test_ignore_regions_exist(gt):
    n_ign = 0
    for seq in gt.values():
        for det in seq.frames.values():
            n_ign += int((det.classes == 10).sum())
            assert (det.classes == 10).sum() <= 1
    assert n_ign >= 5


def test_appearance_consistent_over_time(data, gt):
    lay = KittiMOTSLayout(data)
    within, between = [], []
    for s, seq in gt.items():
        means: dict[int, list] = {}
        for t in range(F):
            img = lay.read_image(s, t).astype(np.float64)
            det = seq.frame(t)
            bm = det.get_bitmaps()
            for k in range(len(det)):
                if det.classes[k] != 10 and bm[k].sum() >= 60:
                    means.setdefault(int(det.ids[k]), []).append(img[bm[k]].mean(axis=0))
        per = {i: np.array(v) for i, v in means.items() if len(v) >= 8}
        for v in per.values():
            within.append(np.linalg.norm(v - v.mean(0), axis=1).mean())
        keys = sorted(per)
        for i in range(len(keys)):
            for j in range(i + 1, len(keys)):
                between.append(np.linalg.norm(per[keys[i]].mean(0) - per[keys[j]].mean(0)))
    assert len(within) >= 5
    assert np.median(within) < 0.5 * np.median(between)


def test_deterministic_bytes(tmp_path):
    cfg = SynthConfig(width=160, height=64, frames=6, sequences=2, seed=7)
    generate(tmp_path / "a", cfg, progress=False)
    generate(tmp_path / "b", cfg, progress=False)
    generate(tmp_path / "c", SynthConfig(width=160, height=64, frames=6, sequences=2, seed=8), progress=False)
    fa = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file())
    fb = sorted(p.relative_to(tmp_path / "b") for p in (tmp_path / "b").rglob("*") if p.is_file())
    assert fa == fb
    fa = [p for p in fa if p.name != "run.json"]
    for p in fa:
        assert (tmp_path / "a" / p).read_bytes() == (tmp_path / "b" / p).read_bytes(), p
    same = [(tmp_path / "a" / p).read_bytes() == (tmp_path / "c" / p).read_bytes() for p in fa if p.suffix == ".png"]
    assert not any(same)
    assert (tmp_path / "a" / "instances_txt" / "0000.txt").read_bytes() != \
        (tmp_path / "c" / "instances_txt" / "0000.txt").read_bytes()


def test_crossing_scenario_lookalikes(tmp_path):
    cfg = SynthConfig(width=320, height=96, frames=40, sequences=1, seed=3, scenario="crossing", crossing_pairs=3,
                      density=0.3)
    generate(tmp_path / "x", cfg, progress=False)
    lay = KittiMOTSLayout(tmp_path / "x")
    seq = lay.load_gt("0000")
    events = json.loads((tmp_path / "x" / "events.json").read_text())["0000"]
    pairs = [e for e in events if e["type"] == "crossing" and e["lookalike"]]
    assert len(pairs) == 3 and {e["kind"] for e in pairs} <= {"pass", "bounce"}
    checked = 0
    for e in pairs:
        a, b = e["ids"]
        if a is None or b is None:
            continue
        assert a // 1000 == b // 1000  # same class
        cols, areas = {a: [], b: []}, {a: [], b: []}
        for t in range(cfg.frames):
            det = seq.frame(t)
            img = lay.read_image("0000", t).astype(np.float64)
            bm = det.get_bitmaps()
            for k, i in enumerate(det.ids.tolist()):
                if i in cols and bm[k].sum() >= 40 and abs(t - e["frame"]) > 3:
                    cols[i].append(img[bm[k]].mean(0))
                    areas[i].append(bm[k].sum())
        if min(len(cols[a]), len(cols[b])) < 3:
            continue
        # similar size (when unoccluded: the 90th percentile), clearly different appearance
        ra = np.percentile(areas[a], 90) / np.percentile(areas[b], 90)
        assert 0.6 < ra < 1.6, ra
        assert np.linalg.norm(np.mean(cols[a], 0) - np.mean(cols[b], 0)) > 25
        checked += 1
    assert checked >= 2


def test_small_policy_drop_has_no_ignore(tmp_path):
    cfg = SynthConfig(width=160, height=64, frames=10, sequences=1, seed=2, small_policy="drop")
    generate(tmp_path / "d", cfg, progress=False)
    seq = read_txt(tmp_path / "d" / "instances_txt" / "0000.txt", num_frames=10)
    assert all((d.classes != 10).all() for d in seq.frames.values())


def test_backgrounds_folder(tmp_path):
    """Real frames as backgrounds: where no object is drawn, the frame is the given image
    (up to the sequence's exposure / white balance gain)."""
    bgdir = tmp_path / "bg"
    bgdir.mkdir()
    bg = np.zeros((64, 160, 3), np.uint8)
    bg[:, :80] = (10, 200, 30)
    bg[:, 80:] = (200, 40, 120)
    bg[20:40] //= 2
    cv2.imwrite(str(bgdir / "a.png"), bg)
    cfg = SynthConfig(width=160, height=64, frames=3, sequences=1, seed=0, backgrounds=str(bgdir),
                      noise_sigma=0, blur_sigma=0, density=0.2, occluder_prob=0.0)
    generate(tmp_path / "d", cfg, progress=False)
    img = cv2.imread(str(tmp_path / "d" / "training" / "image_02" / "0000" / "000000.png")).astype(float)
    ins = cv2.imread(str(tmp_path / "d" / "instances" / "0000" / "000000.png"), cv2.IMREAD_UNCHANGED)
    free = ins == 0
    for c in range(3):
        r = np.corrcoef(img[..., c][free], bg[..., c][free].astype(float))[0, 1]
        assert r > 0.9, (c, r)
    with pytest.raises(ValueError, match="no .png"):
        generate(tmp_path / "e", SynthConfig(width=160, height=64, frames=1, sequences=1,
                                             backgrounds=str(tmp_path / "d" / "instances_txt")), progress=False)
    assert not (tmp_path / "e").exists()


def test_config_yaml_and_errors(tmp_path):
    y = tmp_path / "s.yaml"
    y.write_text("width: 200\nheight: 80\nframes: 5\nscenario: mixed\n")
    cfg = load(SynthConfig, y)
    assert (cfg.width, cfg.height, cfg.frames, cfg.scenario) == (200, 80, 5, "mixed")
    y.write_text("widht: 200\n")
    with pytest.raises(ValueError, match="unknown key"):
        load(SynthConfig, y)
    with pytest.raises(ValueError, match="scenario"):
        SynthConfig(scenario="nope")
    # splits: the last sequences are val, one train sequence kept unless val_fraction is 1
    assert SynthConfig(sequences=4).val_sequences() == [3]
    assert SynthConfig(sequences=8, val_fraction=0.5).val_sequences() == [4, 5, 6, 7]
    assert SynthConfig(sequences=2, val_fraction=0.9).val_sequences() == [1]
    assert SynthConfig(sequences=1, val_fraction=1.0).val_sequences() == [0]
    assert SynthConfig(sequences=1).val_sequences() == []
    assert SynthConfig(sequences=3, scenario="mixed").scenario_of(2) == "crossing"
    assert SynthConfig(sequences=3, scenario="mixed").scenario_of(0) == "default"


def test_cli(tmp_path, capsys):
    out = tmp_path / "D"
    rc = main(["synth", "--out", str(out), "--sequences", "2", "--frames", "5", "--size", "160x64",
               "--seed", "1", "--quiet"])
    assert rc == 0
    assert KittiMOTSLayout(out).sequences() == ["0000", "0001"]
    assert KittiMOTSLayout(out).image_size("0000") == (64, 160)
    # a YAML config, overridden by options
    y = tmp_path / "c.yaml"
    y.write_text("frames: 3\nsequences: 1\nwidth: 200\nheight: 70\nscenario: crossing\n")
    assert main(["synth", "--out", str(tmp_path / "Y"), "--config", str(y), "--size", "180x60", "--quiet"]) == 0
    assert KittiMOTSLayout(tmp_path / "Y").image_size("0000") == (60, 180)
    assert KittiMOTSLayout(tmp_path / "Y").num_frames("0000") == 3
    # a non-empty output folder is refused; a bad size is an error
    assert main(["synth", "--out", str(out), "--frames", "2", "--quiet"]) == 1
    assert "not empty" in capsys.readouterr().err
    assert main(["synth", "--out", str(tmp_path / "E"), "--size", "160by64", "--quiet"]) == 1
    assert not (tmp_path / "E").exists()
    assert not list(tmp_path.glob(".*partial*"))



def test_real_frames_as_backgrounds(real_data, tmp_path):
    """The shipped KITTI frames work as --backgrounds and the output still validates."""
    out = tmp_path / "r"
    generate(out, SynthConfig(width=320, height=96, frames=4, sequences=1, seed=0,
                              backgrounds=str(real_data / "kitti_frames" / "0001")), progress=False)
    lay = KittiMOTSLayout(out)
    assert lay.image_size("0000") == (96, 320)
    read_txt(out / "instances_txt" / "0000.txt", num_frames=4, validate=True)


def test_moving_camera_sequences(tmp_path):
    """ego_prob=1: valid GT with objects, and in an empty scene the road flows past
    (ground pixels change between frames) while under a static camera they change only by
    the exposure flicker."""
    generate(tmp_path / "g", SynthConfig(width=240, height=80, frames=12, sequences=1, seed=4, ego_prob=1.0),
             progress=False)
    seq = read_txt(tmp_path / "g" / "instances_txt" / "0000.txt", num_frames=12, validate=True)
    assert sum(len(d) for d in seq.frames.values()) > 10
    rec = json.loads((tmp_path / "g" / "run.json").read_text())
    assert rec["config"]["ego_prob"] == 1.0
    empty = dict(width=240, height=80, frames=8, sequences=1, seed=4, noise_sigma=0, blur_sigma=0, density=0.0,
                 crossings=0, occluder_prob=0.0)
    diffs = {}
    for k, ego in (("e", 1.0), ("s", 0.0)):
        generate(tmp_path / k, SynthConfig(ego_prob=ego, **empty), progress=False)
        lay = KittiMOTSLayout(tmp_path / k)
        a, b = (lay.read_image("0000", t)[40:].astype(float) for t in (0, 6))  # the ground rows
        b *= a.mean() / b.mean()  # undo the global exposure flicker
        diffs[k] = np.abs(a - b).sum(axis=2).mean()
    assert diffs["e"] > 10 and diffs["s"] < 3, diffs
