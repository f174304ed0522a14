"""Segmentation datasets (KITTI MOTS layout txt / PNG, COCO JSON with KINS merging),
augmentation alignment and batch collation."""

import json

import cv2
import numpy as np
import pytest
import torch
from pycocotools import mask as mask_utils
from torchvision import tv_tensors

from motskit.data.containers import Detections
from motskit.data.kitti_mots import read_txt, write_png
from motskit.models.solov2.dataset import COCOSegDataset, KittiMOTSSegDataset, collate, find_seqmap
from motskit.models.solov2.transforms import AugmentConfig, KeepRatioResize, train_transform


def test_kitti_txt_layout_split_and_ignore(toy_kitti):
    root = toy_kitti(splits={"train": ["0000"], "val": ["0001"]})
    ds = KittiMOTSSegDataset(root, split="train")
    assert ds.seqs == ["0000"] and len(ds) == 3
    s = ds[1]
    gt = read_txt(root / "instances_txt" / "0000.txt").frame(1)
    bm = gt.get_bitmaps()
    # ignore region (class 10) left out; car -> 0, pedestrian -> 1, masks identical
    assert s["labels"].tolist() == [0, 1]
    assert torch.equal(s["masks"].bool(), torch.from_numpy(bm[:2]))
    img = cv2.imread(str(root / "image_02" / "0000" / "000001.png"))
    assert torch.equal(s["image"], torch.from_numpy(img[:, :, ::-1].copy()).permute(2, 0, 1))
    assert len(KittiMOTSSegDataset(root, split="val")) == 2
    assert len(KittiMOTSSegDataset(root)) == 5
    with pytest.raises(ValueError, match="no seqmap for split 'test'"):
        find_seqmap(root, "test")


def test_kitti_png_layout_same_as_txt(toy_kitti):
    root = toy_kitti()
    seq = read_txt(root / "instances_txt" / "0000.txt")
    png_root = root.parent / "png"
    for t, det in seq.frames.items():
        write_png(png_root / "instances" / "0000" / f"{t:06d}.png", det)
    (png_root / "image_02").mkdir()
    (png_root / "image_02" / "0000").symlink_to(root / "image_02" / "0000")
    a, b = KittiMOTSSegDataset(root, seqs=["0000"]), KittiMOTSSegDataset(png_root)
    assert len(a) == len(b) == 3
    for i in range(3):
        assert torch.equal(a[i]["masks"], b[i]["masks"]) and torch.equal(a[i]["labels"], b[i]["labels"])


def test_coco_json_kins_polygons_rle_and_merge(tmp_path):
    h, w = 40, 60
    img = np.full((h, w, 3), 90, np.uint8)
    (tmp_path / "images").mkdir()
    cv2.imwrite(str(tmp_path / "images" / "a.png"), img)
    van = np.zeros((h, w), np.uint8); van[5:15, 5:25] = 1
    rle = mask_utils.encode(np.asfortranarray(van)); rle["counts"] = rle["counts"].decode()
    ped_poly = [[40, 10, 50, 10, 50, 30, 40, 30]]  # box 40..50 x 10..30
    data = {
        "images": [{"id": 7, "file_name": "a.png", "height": h, "width": w}],
        "categories": [{"id": i} for i in range(1, 9)],
        "annotations": [
            {"id": 1, "image_id": 7, "category_id": 7, "i_segm": rle, "iscrowd": 0},        # van -> car
            {"id": 2, "image_id": 7, "category_id": 1, "i_segm": ped_poly, "iscrowd": 0},   # cyclist -> ped
            {"id": 3, "image_id": 7, "category_id": 5, "i_segm": ped_poly, "iscrowd": 0},   # tram: dropped
            {"id": 4, "image_id": 7, "category_id": 4, "i_segm": rle, "iscrowd": 1},        # crowd: dropped
        ],
    }
    (tmp_path / "kins.json").write_text(json.dumps(data))
    ds = COCOSegDataset(tmp_path / "kins.json", tmp_path / "images", "kins")
    assert ds.mask_key == "i_segm" and len(ds) == 1
    s = ds[0]
    assert s["labels"].tolist() == [0, 1]
    assert torch.equal(s["masks"][0].bool(), torch.from_numpy(van.astype(bool)))
    ped = mask_utils.decode(mask_utils.merge(mask_utils.frPyObjects(ped_poly, h, w))).astype(bool)
    assert torch.equal(s["masks"][1].bool(), torch.from_numpy(ped))
    assert ped[10:30, 40:50].all() and ped.sum() < 21 * 11 + 1
    # generic COCO ids: person (1) -> pedestrian, car (3) -> car; uncompressed RLE
    unc = {"size": [h, w], "counts": [5 * h + 5, 10, h * w - 5 * h - 15]}
    data2 = {"images": data["images"], "annotations": [
        {"id": 1, "image_id": 7, "category_id": 3, "segmentation": unc, "iscrowd": 0},
        {"id": 2, "image_id": 7, "category_id": 1, "segmentation": ped_poly, "iscrowd": 0},
        {"id": 3, "image_id": 7, "category_id": 18, "segmentation": ped_poly, "iscrowd": 0}]}
    (tmp_path / "coco.json").write_text(json.dumps(data2))
    s2 = COCOSegDataset(tmp_path / "coco.json", tmp_path / "images", "coco")[0]
    assert s2["labels"].tolist() == [0, 1]
    # column-major runs: 5 full columns + 5 pixels off, then 10 on (rows 5..14 of column 5)
    expect = np.zeros((h, w), bool); expect[5:15, 5] = True
    assert torch.equal(s2["masks"][0].bool(), torch.from_numpy(expect))


def test_coco_json_errors(tmp_path):
    (tmp_path / "bad.json").write_text('{"images": []')
    with pytest.raises(ValueError, match="bad.json.*invalid JSON"):
        COCOSegDataset(tmp_path / "bad.json", tmp_path)
    (tmp_path / "x.json").write_text(json.dumps({"images": [], "annotations": [
        {"id": 9, "image_id": 3, "category_id": 3, "segmentation": []}]}))
    with pytest.raises(ValueError, match="annotation 0 .id 9. names unknown image_id 3"):
        COCOSegDataset(tmp_path / "x.json", tmp_path)


def test_augmentation_keeps_masks_aligned():
    # image = mask colour-coded: after resize + flip + jitter, masked pixels keep the object colour
    torch.manual_seed(0)
    h, w = 60, 90
    masks = np.zeros((2, h, w), bool); masks[0, 10:30, 5:40] = True; masks[1, 20:55, 60:70] = True
    img = np.zeros((3, h, w), np.uint8)
    img[:, masks[0]] = 200
    img[2, masks[1]] = 255
    sample = {"image": tv_tensors.Image(torch.from_numpy(img)), "masks": tv_tensors.Mask(torch.from_numpy(masks)),
              "labels": torch.tensor([0, 1]), "meta": {}}
    tf = train_transform(AugmentConfig(short_sizes=(30, 45, 90), max_long=200, flip_prob=0.5,
                                       brightness=0.0, contrast=0.0, saturation=0.0, hue=0.0))
    sizes, flips = set(), 0
    for _ in range(12):
        out = tf(sample)
        im, m = out["image"], out["masks"].bool()
        sizes.add(tuple(im.shape[1:]))
        assert m.shape[1:] == im.shape[1:] and out["labels"].tolist() == [0, 1]
        # interior of mask 0 is grey 200 in every channel; of mask 1 blue-only
        core0 = m[0] & (im[0] > 150)
        assert core0.sum() >= 0.8 * m[0].sum()
        core1 = m[1] & (im[2] > 200) & (im[0] < 50)
        assert core1.sum() >= 0.8 * m[1].sum()
        flips += int(m[1].nonzero()[:, 1].float().mean() < im.shape[2] / 2)
    assert sizes == {(30, 45), (45, 68), (90, 135)}
    assert 0 < flips < 12


def test_keep_ratio_resize_and_collate():
    r = KeepRatioResize([100], max_long=120)
    s = {"image": tv_tensors.Image(torch.zeros(3, 50, 100, dtype=torch.uint8)),
         "masks": tv_tensors.Mask(torch.ones(1, 50, 100, dtype=torch.uint8)), "labels": torch.tensor([1])}
    out = r(s)
    assert tuple(out["image"].shape[1:]) == (60, 120)  # short 100 would give long 200 > 120
    s2 = {"image": tv_tensors.Image(torch.full((3, 40, 33), 5, dtype=torch.uint8)),
          "masks": tv_tensors.Mask(torch.zeros(0, 40, 33, dtype=torch.uint8)), "labels": torch.zeros(0, dtype=torch.int64),
          "meta": {}}
    out["meta"] = {}
    b = collate([out, s2])
    assert b["images"].shape == (2, 3, 64, 128) and b["sizes"] == [(60, 120), (40, 33)]
    assert b["masks"][0].shape == (1, 64, 128) and int(b["masks"][0].sum()) == 60 * 120
    assert int(b["images"][1, :, 40:].sum()) == 0 and int(b["images"][1, :, :, 33:].sum()) == 0
    assert b["masks"][1].shape == (0, 64, 128)


def test_random_crop_keeps_masks_aligned_and_drops_cut_objects():
    # pixel value = column index, so a crop's offset is read off the image; object 1 lies in
    # the right third and vanishes from crops that miss it
    torch.manual_seed(0)
    h, w = 40, 120
    img = torch.arange(w, dtype=torch.uint8).expand(3, h, w).clone()
    masks = np.zeros((2, h, w), bool); masks[0, 5:35, 10:100] = True; masks[1, 10:20, 104:116] = True
    sample = {"image": tv_tensors.Image(img), "masks": tv_tensors.Mask(torch.from_numpy(masks)),
              "labels": torch.tensor([0, 1]), "meta": {}}
    tf = train_transform(AugmentConfig(short_sizes=(40,), max_long=200, flip_prob=0.0, brightness=0.0,
                                       contrast=0.0, saturation=0.0, hue=0.0, crop=(32, 60)))
    kept1 = 0
    for _ in range(20):
        out = tf(sample)
        im, m = out["image"], out["masks"].bool()
        assert tuple(im.shape[1:]) == (32, 60) and m.shape[1:] == (32, 60)
        x0 = int(im[0, 0, 0])
        assert torch.equal(im[0, 0], torch.arange(x0, x0 + 60, dtype=torch.uint8))
        cols = im[0, 0][m[0].any(0)].long()
        assert int(cols.min()) == max(10, x0) and int(cols.max()) == min(99, x0 + 59)
        assert out["labels"].tolist() == ([0, 1] if x0 + 59 >= 104 else [0])
        if len(m) == 2:
            kept1 += 1
            assert set(im[0, 0][m[1].any(0)].tolist()) == set(range(max(104, x0), min(116, x0 + 60)))
    assert 0 < kept1 < 20
    # a frame smaller than the crop is zero-padded
    small = train_transform(AugmentConfig(short_sizes=(20,), max_long=200, flip_prob=0.0, brightness=0.0,
                                          contrast=0.0, saturation=0.0, hue=0.0, crop=(32, 60)))(sample)
    assert tuple(small["image"].shape[1:]) == (32, 60) and int(small["image"][:, 20:].sum()) == 0


def test_resize_crop_matches_resize_then_crop():
    # one crop-and-resize of the original = resize of the whole frame, then the crop: masks
    # exactly (nearest, integer scale 2), the image within 1 grey level
    from torchvision.transforms.v2 import functional as TF

    from motskit.models.solov2.transforms import ResizeCrop

    torch.manual_seed(0)
    h, w = 40, 120
    img = (torch.arange(w, dtype=torch.uint8) * 2).expand(3, h, w).clone()
    masks = np.zeros((2, h, w), bool); masks[0, 5:35, 10:100] = True; masks[1, 10:20, 104:116] = True
    image, mask = tv_tensors.Image(img), tv_tensors.Mask(torch.from_numpy(masks).to(torch.uint8))
    tf = ResizeCrop([80], max_long=500, crop=(32, 60))
    seen = set()
    for _ in range(10):
        params = tf.make_params([image])
        y0, x0, hh, ww = params["window"]
        assert (hh, ww) == (16, 30)
        seen.add((y0, x0))
        out_i, out_m = tf.transform(image, params), tf.transform(mask, params)
        ref_i = TF.resize(image, [80, 240], antialias=True)[:, 2 * y0:2 * y0 + 32, 2 * x0:2 * x0 + 60]
        ref_m = TF.resize(mask, [80, 240])[:, 2 * y0:2 * y0 + 32, 2 * x0:2 * x0 + 60]
        assert torch.equal(out_m, ref_m)
        assert int((out_i.int() - ref_i.int()).abs()[:, :, 1:-1].max()) <= 1
    assert len(seen) > 5
    # through the sample pipeline: sizes, labels, alignment
    sample = {"image": image, "masks": mask, "labels": torch.tensor([0, 1]), "meta": {}}
    out = train_transform(AugmentConfig(short_sizes=(80,), max_long=500, flip_prob=0.0, brightness=0.0,
                                        contrast=0.0, saturation=0.0, hue=0.0, crop=(32, 60)))(sample)
    assert tuple(out["image"].shape[1:]) == (32, 60) and out["masks"].shape[1:] == (32, 60)


def test_cache_returns_the_same_samples_without_reading_again(toy_kitti):
    root = toy_kitti()
    plain, cached = KittiMOTSSegDataset(root, seqs=["0000"]), KittiMOTSSegDataset(root, seqs=["0000"], cache=True)
    want = [plain[i] for i in range(3)]
    first = [cached[i] for i in range(3)]
    for p in (root / "image_02" / "0000").iterdir():
        p.unlink()
    for i in range(3):
        again = cached[i]
        for got in (first[i], again):
            assert torch.equal(got["image"], want[i]["image"]) and torch.equal(got["masks"].bool(), want[i]["masks"].bool())
            assert torch.equal(got["labels"], want[i]["labels"]) and got["meta"] == want[i]["meta"]
        again["image"][:] = 0  # a caller's in-place change does not reach the cache
    assert torch.equal(cached[0]["image"], want[0]["image"])
    with pytest.raises(Exception):
        plain[0]  # the files are gone: only the cache could answer
    from motskit.models.solov2.train import TrainSegConfig
    with pytest.raises(ValueError, match="num_workers: 0"):
        TrainSegConfig(cache=True, num_workers=1)
