"""KITTI MOTS txt / PNG / seqmap IO, the dataset layout, validation errors, the writer, and
the real PointTrack result files."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from motskit.data import masks as mk
from motskit.data.containers import Detections
from motskit.data.errors import MOTSFormatError
from motskit.data.kitti_mots import (
    KittiMOTSLayout,
    detections_to_png,
    png_to_detections,
    read_png,
    read_png_sequence,
    read_seqmap,
    read_txt,
    write_png,
    write_seqmap,
    write_txt,
)

H, W = 12, 20


def rect(x0, y0, x1, y1, h=H, w=W):
    m = np.zeros((h, w), bool)
    m[y0:y1, x0:x1] = True
    return m


def rle_str(m):
    return mk.encode(m)[0]["counts"]


def frame_dets(boxes, classes, ids, scores=None):
    return Detections.from_bitmaps(np.stack([rect(*b) for b in boxes]), classes, scores=scores, ids=ids)


@pytest.fixture
def seq_frames():
    return {
        0: frame_dets([(0, 0, 5, 5), (6, 0, 9, 10), (12, 2, 20, 12)], [1, 2, 10], [1001, 2001, 10000]),
        2: frame_dets([(1, 1, 6, 6)], [1], [1001]),
    }


# ---- round trips -------------------------------------------------------------------------


def test_txt_round_trip(tmp_path, seq_frames):
    p = tmp_path / "0000.txt"
    write_txt(p, seq_frames)
    assert not list(tmp_path.glob("*.tmp"))
    s = read_txt(p, num_frames=4)
    assert (s.name, s.height, s.width, s.num_frames, sorted(s.frames)) == ("0000", H, W, 4, [0, 2])
    for t, d in seq_frames.items():
        got = s.frames[t]
        assert list(got.ids) == list(d.ids) and list(got.classes) == list(d.classes)
        assert np.array_equal(got.get_bitmaps(), d.get_bitmaps())
    assert p.read_text().splitlines()[0].split(" ")[:5] == ["0", "1001", "1", str(H), str(W)]
    assert read_txt(p).num_frames == 3  # inferred: last frame + 1


def test_txt_scores_crlf_unsorted_blank_lines(tmp_path, seq_frames):
    p = tmp_path / "a.txt"
    write_txt(p, {0: frame_dets([(0, 0, 5, 5), (6, 0, 9, 10)], [1, 2], [3, 4], scores=[0.25, 0.75])},
              with_scores=True)
    s = read_txt(p, with_scores=True)
    assert s.frames[0].scores == pytest.approx([0.25, 0.75])
    lines = p.read_text().splitlines()
    p.write_text("\r\n".join([lines[1], "", lines[0]]) + "\r\n")  # CRLF, reversed, blank line
    s2 = read_txt(p, with_scores=True)
    assert list(s2.frames[0].ids) == [4, 3]
    with pytest.raises(MOTSFormatError, match="expected 6 space-separated"):
        read_txt(p)  # 7 columns without with_scores
    # ignore_ids: ids become -1 and duplicate ids / overlaps are not checked (detections)
    det = read_txt(p, with_scores=True, ignore_ids=True)
    assert list(det.frames[0].ids) == [-1, -1]


def test_png_round_trip(tmp_path, seq_frames):
    d = seq_frames[0]
    img = detections_to_png(d)
    assert img.dtype == np.uint16 and set(np.unique(img)) == {0, 1001, 2001, 10000}
    p = tmp_path / "instances" / "0000" / "000000.png"
    write_png(p, d)
    m = read_png(p)
    assert np.array_equal(m, img.astype(np.int64))
    back = png_to_detections(m)
    assert list(back.ids) == [1001, 2001, 10000] and list(back.classes) == [1, 2, 10]
    assert np.array_equal(back.get_bitmaps(), d.get_bitmaps())
    write_png(tmp_path / "instances" / "0000" / "000003.png", Detections.empty(H, W))
    s = read_png_sequence(tmp_path / "instances" / "0000")
    assert s.num_frames == 4 and sorted(s.frames) == [0] and (s.height, s.width) == (H, W)
    cv2.imwrite(str(tmp_path / "rgb.png"), np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(MOTSFormatError, match="16-bit"):
        read_png(tmp_path / "rgb.png")


def test_png_overlaps_resolved_by_score():
    d = frame_dets([(0, 0, 6, 6), (3, 3, 9, 9)], [1, 1], [1001, 1002], scores=[0.4, 0.9])
    img = detections_to_png(d)
    assert img[4, 4] == 1002 and img[0, 0] == 1001


def test_seqmap_round_trip(tmp_path):
    p = tmp_path / "val.seqmap"
    write_seqmap(p, {"0002": 233, "0006": 270})
    assert p.read_text().splitlines()[0] == "0002 empty 0 232"
    assert read_seqmap(p) == {"0002": 233, "0006": 270}
    p.write_text("0002 empty 0\n")
    with pytest.raises(MOTSFormatError, match="line 1"):
        read_seqmap(p)


# ---- the dataset layout as downloaded -----------------------------------------------------


def test_real_layout(tmp_path, seq_frames):
    root = tmp_path / "KITTI_MOTS"
    write_txt(root / "instances_txt" / "0000.txt", seq_frames)
    for t in range(4):
        write_png(root / "instances" / "0000" / f"{t:06d}.png", seq_frames.get(t, Detections.empty(H, W)))
        write_png(root / "instances" / "0001" / f"{t:06d}.png", seq_frames.get(t, Detections.empty(H, W)))
        for s in ("0000", "0001"):
            d = root / "training" / "image_02" / s
            d.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(d / f"{t:06d}.png"), np.full((H, W, 3), t, np.uint8))
    lay = KittiMOTSLayout(root)
    assert lay.sequences() == ["0000"]  # from instances_txt
    assert lay.num_frames("0000") == 4 and lay.image_size("0000") == (H, W)
    assert lay.image_path("0000", 2).name == "000002.png"
    assert lay.read_image("0000", 3)[0, 0, 0] == 3
    gt = lay.load_gt("0000")
    assert gt.num_frames == 4 and np.array_equal(gt.frames[0].get_bitmaps(), seq_frames[0].get_bitmaps())
    gt_png = lay.load_gt("0001")  # no txt: read from the PNGs
    assert list(gt_png.frames[0].ids) == [1001, 2001, 10000] and gt_png.num_frames == 4
    with pytest.raises(MOTSFormatError, match="frame 9"):
        lay.image_path("0000", 9)
    with pytest.raises(MOTSFormatError, match="no sequences"):
        KittiMOTSLayout(tmp_path / "empty").sequences()


# ---- validation errors name file, line and frame -----------------------------------------


def _line(t, oid, cls, m, h=H, w=W):
    return f"{t} {oid} {cls} {h} {w} {rle_str(m)}"


def _check_error(tmp_path, lines, match, **kw):
    p = tmp_path / "bad.txt"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(MOTSFormatError, match=match) as e:
        read_txt(p, **kw)
    assert str(p) in str(e.value)
    return e.value


GOOD0 = _line(0, 1001, 1, rect(0, 0, 4, 4))
GOOD1 = _line(1, 1001, 1, rect(0, 0, 4, 4))


def test_error_malformed_line(tmp_path):
    e = _check_error(tmp_path, [GOOD0, "1 1001 1 12 20"], r"line 2: expected 6 space-separated fields")
    assert e.line == 2
    _check_error(tmp_path, [GOOD0, GOOD1.replace("1 1001", "1 abc", 1)], r"line 2: frame, id, class, h, w must be integers")
    _check_error(tmp_path, [GOOD0 + " x"], r"line 1: score is not a number", with_scores=True)
    _check_error(tmp_path, [GOOD0 + " 1.5"], r"line 1, frame 0: score 1.5 outside", with_scores=True)
    _check_error(tmp_path, ["-1" + GOOD0[1:]], r"line 1: negative frame index")
    p = tmp_path / "nonascii.txt"
    p.write_bytes(GOOD0.encode() + b"\xe9\n")
    with pytest.raises(MOTSFormatError, match="non-ASCII"):
        read_txt(p)


def test_error_rle_not_h_by_w(tmp_path):
    other = rle_str(rect(0, 0, 4, 4, h=H, w=W + 2))  # encodes 12x22 but the line says 12x20
    e = _check_error(tmp_path, [GOOD0, f"1 1002 1 {H} {W} {other}"], r"line 2, frame 1: RLE does not decode to 12x20")
    assert e.frame == 1
    _check_error(tmp_path, [f"0 1002 1 {H} {W} " + rle_str(rect(0, 0, 4, 4))[:-1]], r"line 1, frame 0: RLE")
    _check_error(tmp_path, [f"0 1002 1 {H} {W} ab~"], r"line 1, frame 0: RLE .*corrupt")


def test_error_overlap(tmp_path):
    e = _check_error(tmp_path, [GOOD0, GOOD1, _line(1, 2001, 2, rect(2, 2, 8, 8))],
                     r"line 3, frame 1: masks overlap \(lines 2 and 3, ids 1001 and 2001\)")
    assert (e.line, e.frame) == (3, 1)
    # the ignore region counts too
    _check_error(tmp_path, [GOOD0, _line(0, 10000, 10, rect(3, 0, 20, 12))], r"frame 0: masks overlap")


def test_error_duplicate_id(tmp_path):
    _check_error(tmp_path, [GOOD0, _line(0, 1001, 2, rect(10, 0, 14, 4))],
                 r"line 2, frame 0: object id 1001 appears more than once \(lines \[1, 2\]\)")


def test_error_unknown_class(tmp_path):
    _check_error(tmp_path, [GOOD0, _line(1, 3001, 3, rect(0, 0, 4, 4))], r"line 2, frame 1: unknown class 3")


def test_error_frame_beyond_length(tmp_path):
    _check_error(tmp_path, [GOOD0, GOOD1, _line(5, 1001, 1, rect(0, 0, 4, 4))],
                 r"line 3, frame 5: frame index 5 beyond the sequence length 5", num_frames=5)


def test_error_size_mismatch(tmp_path):
    other = _line(1, 1001, 1, rect(0, 0, 4, 4, h=H + 1), h=H + 1)
    _check_error(tmp_path, [GOOD0, other], r"line 2, frame 1: image size 13x20 differs from the sequence's 12x20")
    _check_error(tmp_path, [GOOD0], r"line 1, frame 0: image size 12x20 differs from the sequence's 10x20",
                 size=(10, 20))


def test_validate_false_skips_content_checks(tmp_path):
    p = tmp_path / "x.txt"
    p.write_text(GOOD0 + "\n" + _line(0, 1001, 3, rect(2, 2, 6, 6)) + "\n")
    s = read_txt(p, validate=False)
    assert len(s.frames[0]) == 2


# ---- the writer --------------------------------------------------------------------------


def test_writer_resolves_overlaps_higher_score_wins(tmp_path):
    a, b, c = rect(0, 0, 8, 8), rect(4, 4, 12, 12), rect(5, 5, 7, 7)
    det = Detections.from_bitmaps(np.stack([a, b, c]), [1, 2, 1], scores=[0.3, 0.8, 0.5], ids=[1, 2, 3])
    p = tmp_path / "w.txt"
    write_txt(p, {0: det}, with_scores=True)
    s = read_txt(p, with_scores=True)  # validates: disjoint
    got = s.frames[0]
    assert list(got.ids) == [1, 2]  # mask 3 lay inside the higher-scoring mask 2: dropped
    bm = got.get_bitmaps()
    assert np.array_equal(bm[1], b) and np.array_equal(bm[0], a & ~b)
    assert got.scores == pytest.approx([0.3, 0.8])


def test_writer_keeps_disjoint_masks_and_rejects_bad_ids(tmp_path, seq_frames):
    p = tmp_path / "w.txt"
    write_txt(p, seq_frames)
    before = p.read_text()
    write_txt(p, seq_frames)
    assert p.read_text() == before  # deterministic
    m = np.stack([rect(0, 0, 3, 3), rect(5, 5, 8, 8)])
    with pytest.raises(ValueError, match="without ids"):
        write_txt(p, {0: Detections.from_bitmaps(m, [1, 1])})
    with pytest.raises(ValueError, match="frame 0: track id 7 given to more than one mask"):
        write_txt(p, {0: Detections.from_bitmaps(m, [1, 2], ids=[7, 7])})
    assert p.read_text() == before  # a failed write leaves the old file


# ---- real PointTrack results (KITTI MOTS test split) ---------------------------------------


def test_real_pointtrack_files(real_data):
    root = real_data / "pointtrack_kitti_mots_test"
    files = sorted(root.glob("*/*.txt"))
    assert len(files) == 32
    n_lines = n_masks = 0
    for f in files:
        lines = [ln for ln in f.read_text().splitlines() if ln.strip()]
        s = read_txt(f)  # full validation: RLE sizes, ids, disjoint masks
        n_lines += len(lines)
        n_masks += sum(len(d) for d in s.frames.values())
        assert all(len(ln.split(" ")) == 6 for ln in lines)  # no score column
        want_cls = 1 if f.parent.name == "car" else 2
        assert all((d.classes == want_cls).all() for d in s.frames.values())
        if lines:
            assert (s.height, s.width) == (375, 1242)  # test 0000-0016
            assert all((d.areas > 0).all() for d in s.frames.values())  # no empty masks
    assert n_masks == n_lines == 40369  # nothing dropped


def test_real_pointtrack_car_and_pedestrian_overlap_when_merged(real_data, tmp_path):
    """The per-class files are each valid, but car and pedestrian masks of one frame overlap
    and reuse ids, so they cannot simply be concatenated into one KITTI MOTS result file."""
    root = real_data / "pointtrack_kitti_mots_test"
    cars, peds = root / "car" / "0000.txt", root / "pedestrian" / "0000.txt"
    merged = tmp_path / "0000.txt"
    merged.write_text(cars.read_text() + peds.read_text())
    with pytest.raises(MOTSFormatError, match="0000.txt, line .*frame .*(overlap|more than once)"):
        read_txt(merged)
    # the writer makes a valid file once ids are made distinct: overlaps resolved, not dropped silently
    c, p = read_txt(cars), read_txt(peds)
    frames, n_in = {}, 0
    for t in sorted(set(c.frames) | set(p.frames)):
        parts = [d for d in (c.frames.get(t), p.frames.get(t)) if d is not None]
        dets = [Detections(d.height, d.width, d.classes, d.scores, d.ids + (100000 if k else 0), rles=d.rles)
                for k, d in enumerate(parts)] if len(parts) == 2 else parts
        n_in += sum(len(d) for d in dets)
        frames[t] = dets[0] if len(dets) == 1 else Detections(
            375, 1242, np.concatenate([d.classes for d in dets]), np.concatenate([d.scores for d in dets]),
            np.concatenate([d.ids for d in dets]), rles=dets[0].rles + dets[1].rles)
    write_txt(merged, frames)
    s = read_txt(merged)
    n_out = sum(len(d) for d in s.frames.values())
    assert n_out <= n_in and n_in - n_out < 10  # only masks wholly covered by another vanish
