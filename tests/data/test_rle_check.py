"""rle_totals (validation of compressed RLE strings without decoding) against pycocotools'
decode and an independent pure-Python transcription of pycocotools' rleFrString."""

from __future__ import annotations

import numpy as np
from pycocotools import mask as mask_utils

from motskit.data.rle_check import rle_totals


def ref_parse(s: str):
    """Runs of a counts string, as pycocotools' rleFrString computes them (signed, no wrap);
    None if a char is outside 48..111 or the string ends inside a group."""
    runs, p = [], 0
    while p < len(s):
        x = k = 0
        more = True
        while more:
            if p >= len(s):
                return None
            c = ord(s[p]) - 48
            if c < 0 or c > 63:
                return None
            x |= (c & 0x1F) << (5 * k)
            more = bool(c & 0x20)
            p += 1
            k += 1
            if not more and (c & 0x10):
                x |= -1 << (5 * k)
        if len(runs) > 2:
            x += runs[-2]
        runs.append(x)
    return runs


def encode(m):
    return mask_utils.encode(np.asfortranarray(m.astype(np.uint8)))["counts"].decode("ascii")


def test_valid_strings_total_h_times_w_like_decode():
    rng = np.random.default_rng(0)
    counts, sizes = [], []
    for _ in range(300):
        h, w = rng.integers(1, 40, 2)
        m = rng.random((h, w)) < rng.random()
        if rng.random() < 0.3:  # blobby masks give long runs (multi-char groups)
            m = np.zeros((h, w), bool)
            m[rng.integers(0, h):, rng.integers(0, w):] = True
        counts.append(encode(m))
        sizes.append((h, w))
    totals, ok = rle_totals(counts)
    assert ok.all()
    for s, (h, w), tot in zip(counts, sizes, totals):
        dec = mask_utils.decode({"size": [int(h), int(w)], "counts": s})
        assert tot == dec.size == h * w


def test_large_masks_long_groups():
    m = np.zeros((375, 1242), bool)
    m[100:300, 200:1000] = True
    m[0, 0] = True
    s = encode(m)
    totals, ok = rle_totals([s, s.encode("ascii")])  # bytes accepted too
    assert ok.all() and (totals == 375 * 1242).all()


def test_corrupted_strings_match_reference():
    rng = np.random.default_rng(1)
    counts = []
    for _ in range(2000):
        h, w = rng.integers(1, 25, 2)
        s = encode(rng.random((h, w)) < rng.random())
        r = rng.random()
        if r < 0.2 and len(s) > 1:
            s = s[:-1]
        elif r < 0.4:
            s = s + chr(int(rng.integers(48, 112)))
        elif r < 0.55:
            i = int(rng.integers(0, len(s)))
            s = s[:i] + chr(int(rng.integers(40, 125))) + s[i + 1:]
        elif r < 0.6:
            s = ""
        counts.append(s)
    totals, ok = rle_totals(counts)
    n_bad = 0
    for s, tot, good in zip(counts, totals, ok):
        runs = ref_parse(s)
        if runs is None or any(x < 0 for x in runs):
            assert not good, s
            n_bad += 1
        else:
            assert good, s
            assert tot == sum(runs), s
    assert n_bad > 100


def test_negative_run_is_flagged():
    # runs 5, 3, 4 then a delta of -10 on run 3 (3 - 10 < 0): chars for 5, 3, 4, -10
    def enc(x):
        out = []
        more = True
        while more:
            c = x & 0x1F
            x >>= 5
            more = not ((c & 0x10) == 0 and x == 0 or (c & 0x10) != 0 and x == -1)
            if more:
                c |= 0x20
            out.append(chr(c + 48))
        return "".join(out)

    s = enc(5) + enc(3) + enc(4) + enc(-10)
    assert ref_parse(s) == [5, 3, 4, -7]
    totals, ok = rle_totals([s, enc(5) + enc(3)])
    assert list(ok) == [False, True] and totals[1] == 8


def test_empty_inputs():
    t, ok = rle_totals([])
    assert t.shape == (0,) and ok.shape == (0,)
    t, ok = rle_totals(["", ""])
    assert list(t) == [0, 0] and ok.all()


def test_chunked_processing_equals_single_pass(monkeypatch):
    import motskit.data.rle_check as rc

    rng = np.random.default_rng(5)
    counts = [encode(rng.random((9, 13)) < 0.5) for _ in range(200)] + ["", "a~", "0"]
    ref = rc._rle_totals(counts)
    monkeypatch.setattr(rc, "CHUNK_CHARS", 50)  # forces many batches, strings never split
    got = rc.rle_totals(counts)
    assert np.array_equal(got[0], ref[0]) and np.array_equal(got[1], ref[1])
    assert got[1][:200].all() and (got[0][:200] == 9 * 13).all()
