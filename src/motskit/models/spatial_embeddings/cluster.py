"""Spatial Embeddings inference: the raw (2 + n_sigma + classes, H, W) map -> instances
(shared/spec/spatial_embeddings.md §2), the same instances as the specified greedy
procedure (cluster_ref.cluster_reference). Two paths: on the CPU, the greedy walk itself on
numpy arrays of the foreground pixels (_cluster_cpu: no host sync to save there); on other
devices, batched rounds of tensor ops with a few host syncs per round and none per seed
(_cluster_batched).

The CPU walk. Candidates (seed >= threshold) are ranked `prefix` at a time (a partition,
then a sort of those few by seed, ties by row-major index as argmax breaks them); the walk
visits the next one not clustered yet, marks it clustered, tests its proposal, applies the
accept rule (more than min_pixel pixels, more than half unclustered) and marks the proposal
clustered, until at most min_pixel pixels are unclustered or no candidate is left, exactly
the reference's loop. A seed is tested only on the pixels its proposal can hold: the
foreground pixels are ordered tile by tile (256 columns, row-major inside a tile), runs of
1024 of them keep the bounding box of their embeddings, and a seed tests the runs whose box
meets its bound |e - c| < 1.001 / sqrt(s) + 1e-6 per axis (its term alone must stay below
the cut-off, < 1), as a few slices. The instance ids go into an int32 array by an
elementwise max (ids grow along the walk, so the later instance overwrites).

Why the batched rounds give the same result. The greedy procedure visits seeds in
descending seed order among unclustered pixels, and every visited seed marks its whole
proposal clustered, accepted or not. So the sequence of visited seeds depends only on which
candidate pixels fall in which proposals, never on the accept decisions. A round takes the
first still-unclustered candidates in seed order (ties: row-major, as argmax; at most
`prefix`, by top-k on a unique integer key), computes their mutual coverage (one prefix x
prefix tensor op) and reads off the chain of visited seeds on the host: the first
candidate, then the first one not covered by an earlier chain member, ... (exact inside the
prefix; a prefix fully covered ends the round). The chain is processed in batches of up to
23 seeds: each batch's proposals are tested as tensor ops, (K, N) 0/1 floats, and two
matrix-vector products with powers of two turn them into per-pixel codes that are exact
float32 integers: seed j of the batch as 2^(22 - j) plus 2^23 for pixels clustered earlier,
so the float's exponent field (one shift) is the first seed clustering the pixel, and a
bincount of it gives every seed's unclustered count at its turn (the accept and stop rules
are applied on the host to the k numbers); and the accepted seeds as 2^j, whose exponent
field is the last accepted proposal holding the pixel (an elementwise max). Only when a
round's chain brings the seeds tested past `direct_seeds`, or is itself at least half that
long, are the foreground pixels reordered by e_x bin (an index built once per map), so that
each later seed is tested on the pixels of its e_x band only (a slice).

Both paths evaluate tanh, sigmoid and the grid on the foreground pixels only (seed logit >
0, a superset of sigmoid > 0.5), with the same elementwise float32 arithmetic as the
full-map reference, and test exp(-a) > 0.5 as a < t for the float32 cut-off t of this
device's exp, found once per device by evaluating exp on the float32 values next to ln 2
(vectorised and scalar code paths; if they disagreed or were not monotonic there, the test
would evaluate exp).

Where the time goes (CPU path, 1 thread, the 375 x 1242 maps of benchmarks/se_clustering.py,
min of 40 calls at a quiet moment; this machine's speed varies by up to 1.7x from run to
run, the reference's alike): with 4 seeds visited (59k foreground pixels) 2.6 ms, of which
the work on every foreground pixel is 1.9 ms: foreground index 0.43 (compare 0.10, the
tile-ordered indices 0.33), tanh 0.42, the gathers of seed logits + sigmoid 0.15,
embeddings 0.25 and grid 0.24, the output map (zeros 0.20, scatter 0.12); the walk itself
is 0.5 ms (two rankings of candidates, 4 tests). With 22 seeds (125k pixels) 6.9 ms: 4.1
fixed, 2.7 the walk (about 0.12 ms a seed, a test on about a quarter of the pixels). In one
interleaved run the previous single path (batched rounds on the CPU too) took 8.2 / 24.0 ms
on these two maps, this one 4.6 / 10.5 (the reference 37 / 147): it tested every
foreground pixel against each seed up to the band index and paid torch's per-op overhead
on small tensors at every round and batch. The reference and this module share
`coordinate_grid` and `relabel` (the CPU path renumbers with numpy's bincount, the same
rule).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import torch

_GRID_W, _GRID_H = 2048, 1024


def coordinate_grid(h: int, w: int, device="cpu") -> torch.Tensor:
    """(2, h, w): x = column * 2 / 2047, y = row / 1023, exactly the reference's
    linspace(0, 2, 2048) x linspace(0, 1, 1024) grid, cropped (extended past it by the
    same step for larger images)."""
    xs, ys = _grid_axes(h, w, device)
    return torch.stack([xs[None, :].expand(h, w), ys[:, None].expand(h, w)], 0)


def _grid_axes(h: int, w: int, device) -> tuple[torch.Tensor, torch.Tensor]:
    """The grid's x values per column and y values per row (see coordinate_grid)."""
    xs = torch.linspace(0, 2, _GRID_W, device=device)
    ys = torch.linspace(0, 1, _GRID_H, device=device)
    if w > _GRID_W:
        xs = torch.cat([xs, torch.arange(_GRID_W, w, device=device, dtype=torch.float32) * (2.0 / (_GRID_W - 1))])
    if h > _GRID_H:
        ys = torch.cat([ys, torch.arange(_GRID_H, h, device=device, dtype=torch.float32) * (1.0 / (_GRID_H - 1))])
    return xs[:w], ys[:h]


def relabel(instance_map: torch.Tensor, scores: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Drop ids that hold no pixel and renumber the rest 1..n in id order; scores follow."""
    present = torch.bincount(instance_map.reshape(-1), minlength=len(scores) + 1)[1:len(scores) + 1] > 0
    if bool(present.all()):
        return instance_map, scores.to(instance_map.device)
    keep = present.nonzero().reshape(-1)
    lut = torch.zeros(len(scores) + 1, dtype=torch.int64, device=instance_map.device)
    lut[keep + 1] = torch.arange(1, len(keep) + 1, device=instance_map.device)
    return lut[instance_map], scores.to(instance_map.device)[keep]


_EXP_CUT: dict[str, float | None] = {}


def _exp_cutoff(device) -> float | None:
    """The float32 t such that, for every float32 a >= 0, torch.exp(-1 * a) > 0.5 on this
    device exactly when a < t; None when the values next to ln 2 do not give one (the
    vectorised and the scalar tail code paths disagree, or the result is not monotonic)."""
    key = str(torch.device(device))
    if key not in _EXP_CUT:
        ln2 = torch.tensor(math.log(2.0), dtype=torch.float32)
        vals = (ln2.view(torch.int32) + torch.arange(-64, 65, dtype=torch.int32)).view(torch.float32)
        v = vals.to(device)
        body = (torch.exp(-1 * v.repeat(8)) > 0.5).view(8, -1).cpu()  # vectorised loop body
        single = torch.cat([torch.exp(-1 * v[i:i + 1]) > 0.5 for i in range(len(v))]).cpu()  # scalar tails
        k = int(single.sum())
        ok = (bool((body == single[None]).all()) and 0 < k < len(vals) and bool(single[:k].all())
              and not bool(single[k:].any()))
        _EXP_CUT[key] = float(vals[k]) if ok else None
    return _EXP_CUT[key]


def _proposal_test(e: torch.Tensor, c: torch.Tensor, s: torch.Tensor, cut: float | None) -> torch.Tensor:
    """e (2, N) embeddings, c (K, 2) centres, s (K, 2) bandwidths -> (K, N) float32, 1 where
    exp(-sum_axis s (e - c)^2) > 0.5 and 0 elsewhere, with the reference's float32
    arithmetic (x * x is what pow(x, 2) computes; the sum of two terms is a + b). With the
    device's cut-off t (see _exp_cutoff) the test is a < t; without, exp is evaluated (the
    exponent clamped at 1 first: exp(-1) < 0.5, no decision changes, no slow denormals)."""
    a = e[None, 0] - c[:, 0:1]
    a.mul_(a).mul_(s[:, 0:1])
    b = e[None, 1] - c[:, 1:2]
    b.mul_(b).mul_(s[:, 1:2])
    a.add_(b)
    if cut is not None:
        return a.lt_(cut)
    a.clamp_(max=1.0).neg_().exp_()
    return a.sub_(0.5).sign_().clamp_(min=0.0)


_MAX_BITS = 23  # seeds per batch: their bits and the clustered bit 2^23 are exact float32 sums
_CLUSTERED = float(2 ** _MAX_BITS)
_DIRECT_SEEDS = 32  # seeds tested on all pixels before the e_x band index is built (see cluster's docstring)
_BINS = 16384  # e_x bins of the band index


def _chain(cov: np.ndarray, limit: int) -> list[int]:
    """Visited seeds of a prefix, in order, from its coverage (cov[j, i]: candidate i is
    marked clustered by seed j; the diagonal is set)."""
    covered = np.zeros(cov.shape[0], dtype=bool)
    chain: list[int] = []
    while len(chain) < limit:
        free = np.flatnonzero(~covered)
        if len(free) == 0:
            break
        j = int(free[0])
        chain.append(j)
        covered |= cov[j]
    return chain


def _nonzero(mask: torch.Tensor) -> torch.Tensor:
    """Indices of the True entries of a 1-d bool tensor, int64, on its device."""
    if mask.device.type == "cpu":
        return torch.from_numpy(np.flatnonzero(mask.numpy()))
    return mask.nonzero().reshape(-1)


def _foreground(logit: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(h, w) float32 logits -> flat indices, rows and columns of the entries > 0, int64, in
    row-major order (numpy on the CPU: its compare and flatnonzero are 4-5x faster than
    torch's there at 1 thread, and the rows come from the row boundaries, no division)."""
    h, w = logit.shape
    if logit.device.type == "cpu":
        idx = np.flatnonzero(logit.numpy() > 0)
        starts = np.searchsorted(idx, np.arange(h + 1) * w)
        rows = np.repeat(np.arange(h), np.diff(starts))
        return torch.from_numpy(idx), torch.from_numpy(rows), torch.from_numpy(idx - rows * w)
    idx = (logit.reshape(-1) > 0).nonzero().reshape(-1)
    rows = torch.div(idx, w, rounding_mode="floor")
    return idx, rows, idx - rows * w


def _keys(seed: torch.Tensor, idx: torch.Tensor, cand: torch.Tensor) -> torch.Tensor:
    """Unique int64 ranks of the candidates: the seed's float32 bits (monotonic for positive
    floats), ties broken by row-major pixel order (argmax's order: the smaller flat index
    first)."""
    bits = seed.index_select(0, cand).view(torch.int32).to(torch.int64)
    return (bits << 32) + ((1 << 32) - 1 - idx.index_select(0, cand))


def _scatter(size: int, index: torch.Tensor, values: torch.Tensor) -> torch.Tensor:
    """zeros(size) with values at index (int64)."""
    if index.device.type == "cpu":
        out = np.zeros(size, dtype=np.int64)
        out[index.numpy()] = values.numpy()
        return torch.from_numpy(out)
    return torch.zeros(size, dtype=torch.int64, device=index.device).index_copy_(0, index, values)


_EXP_BIAS = 127  # float32 exponent field of 2^0
_EXP_TOP = _EXP_BIAS + _MAX_BITS  # exponent field of _CLUSTERED


def _exponent(x: torch.Tensor) -> torch.Tensor:
    """The exponent field of non-negative float32 values (int32): 127 + floor(log2 x) for
    x >= 1, 0 for 0; for the integer-valued codes, 127 + the index of the highest set bit."""
    return x.view(torch.int32) >> 23


class _BandIndex:
    """The foreground pixels ordered by e_x bin: a seed's e_x band is the slice
    [starts[b_lo], ends[b_hi]) of that order."""

    def __init__(self, ex: torch.Tensor):
        finite = torch.isfinite(ex)
        lo, hi = torch.aminmax(ex if bool(finite.all()) else ex[finite]) if bool(finite.any()) else (0.0, 0.0)
        self.lo = float(lo)
        self.scale = (_BINS - 1) / max(float(hi) - self.lo, 1e-12)
        # ex - lo >= 0, so truncation is floor; float32 rounding moves a value by far less
        # than the one-bin margin of `band`; a NaN embedding (it passes no test) goes to bin 0
        bins = torch.nan_to_num((ex - self.lo).mul_(self.scale), nan=0.0).clamp_(0, _BINS - 1).to(torch.int16)
        self.perm = torch.sort(bins, stable=True).indices
        counts = torch.bincount(bins, minlength=_BINS)
        self.ends = torch.cumsum(counts, 0)
        self.starts = self.ends - counts

    def band(self, cx: torch.Tensor, sx: torch.Tensor) -> tuple[list[int], list[int]]:
        """Per seed, the [lo, hi) range of the ordered pixels that can pass its test: the x
        term alone must stay below the cut-off (< 1), s_x (e_x - c_x)^2 < 1, so |e_x - c_x| <
        1 / sqrt(s_x); widened by a relative and absolute margin and one bin each side."""
        r = torch.nan_to_num(torch.rsqrt(sx.to(torch.float64)), nan=float("inf"), posinf=float("inf")) * 1.001 + 1e-6
        c = cx.to(torch.float64)
        r = torch.where(torch.isnan(c), float("inf"), r)  # a NaN centre: the whole order (it holds its seed)
        c = torch.nan_to_num(c, nan=0.0)

        def bin_of(v):
            return ((v - self.lo) * self.scale).floor().clamp(0, _BINS - 1).to(torch.int64)

        b_lo = (bin_of(c - r) - 1).clamp(0, _BINS - 1)
        b_hi = (bin_of(c + r) + 1).clamp(0, _BINS - 1)
        return self.starts[b_lo].tolist(), self.ends[b_hi].tolist()  # host sync


def _groups(lo: list[int], hi: list[int], slack: int = 16384) -> list[tuple[list[int], int, int]]:
    """Seeds (by their bands) -> groups tested together on one slice: seeds sorted by band
    start, a group grows while its slice stays within twice the sum of its bands."""
    order = sorted(range(len(lo)), key=lambda j: lo[j])
    groups: list[tuple[list[int], int, int]] = []
    for j in order:
        if hi[j] <= lo[j]:
            continue
        if groups:
            g, a, b = groups[-1]
            na, nb = min(a, lo[j]), max(b, hi[j])
            if (nb - na) * (len(g) + 1) <= 2 * (sum(hi[i] - lo[i] for i in g) + hi[j] - lo[j]) + slack:
                groups[-1] = (g + [j], na, nb)
                continue
        groups.append(([j], lo[j], hi[j]))
    return groups


def _merge(groups) -> list[tuple[int, int]]:
    out: list[list[int]] = []
    for _, a, b in sorted(groups, key=lambda g: g[1]):
        if out and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return [(a, b) for a, b in out]


def _bit_index(x: torch.Tensor) -> torch.Tensor:
    """Index of the highest set bit of positive int32 values below 2^24 (0 for 0)."""
    return (torch.frexp(x.to(torch.float32)).exponent - 1).clamp_(min=0).to(torch.int64)


# ---------------------------------------------------------------------------------------------
# CPU path: the greedy walk itself, on numpy views of the foreground arrays

_TILE = 256  # columns per tile of the CPU pixel order
_SEG = 1024  # pixels per bounding box of the CPU path
_GAP = 4  # boxes: runs of boxes to test closer than this are tested as one slice


@functools.lru_cache(maxsize=4)
def _cpu_layout(h: int, w: int, tile: int) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int]]]:
    """(h, w) flat pixel ids, the coordinate grid as (h * w) pairs (x, y) of float32 (one
    8-byte gather per pixel), and the column tiles."""
    ids = np.arange(h * w).reshape(h, w)
    grid = np.ascontiguousarray(coordinate_grid(h, w).reshape(2, -1).numpy().T).view(np.int64).reshape(-1)
    ids.flags.writeable = grid.flags.writeable = False
    return ids, grid, [(a, min(a + tile, w)) for a in range(0, w, tile)]


def _test_np(ex: np.ndarray, ey: np.ndarray, cx, cy, sx, sy, cut: float | None) -> np.ndarray:
    """_proposal_test for one seed on numpy float32 arrays (bool); the same float32 operations."""
    a = np.subtract(ex, cx)
    np.multiply(a, a, out=a)
    np.multiply(a, sx, out=a)
    b = np.subtract(ey, cy)
    np.multiply(b, b, out=b)
    np.multiply(b, sy, out=b)
    np.add(a, b, out=a)
    if cut is not None:
        return np.less(a, cut)
    return (torch.from_numpy(a).clamp_(max=1.0).neg_().exp_() > 0.5).numpy()


def _reach(s: float) -> float:
    """A bound on |e - c| along an axis of bandwidth s for a pixel that passes: its term alone
    must stay below the cut-off (< 1), s (e - c)^2 < 1, widened by a relative and absolute
    margin; inf for s = 0 (no bound), NaN for a NaN s (no pixel passes)."""
    return 1.001 / math.sqrt(s) + 1e-6 if s > 0 else (math.inf if s == 0 else math.nan)


@np.errstate(invalid="ignore", over="ignore")  # 0 * inf and inf * 0 bandwidths: NaN, as in the reference
def _cluster_cpu(prediction: torch.Tensor, n_sigma: int, threshold: float, min_pixel: int, seed_channel: int,
                 prefix: int = 256) -> tuple[torch.Tensor, torch.Tensor]:
    """`cluster` for a CPU map: the reference's greedy loop, one visited seed at a time (no
    host sync to save on the CPU) on the foreground pixels only, each seed tested on the
    pixels of the bounding boxes its own bound meets. Arguments are checked by `cluster`."""
    _, h, w = prediction.shape
    flat = prediction.detach().reshape(prediction.shape[0], -1)
    logit = flat[2 + n_sigma + seed_channel].to(torch.float32).numpy()
    ids, grid, tiles = _cpu_layout(h, w, _TILE)
    fg = logit.reshape(h, w) > 0
    # foreground pixels tile by tile (row-major inside a tile), so that a run of _SEG pixels
    # holds a compact patch of the image and its embeddings' bounding box stays small
    idx = np.concatenate([ids[:, a:b][fg[:, a:b]] for a, b in tiles]) if len(tiles) > 1 else ids[fg]
    seed = torch.sigmoid_(torch.from_numpy(logit.take(idx))).numpy()
    if idx.size and seed.min() <= 0.5:  # sigmoid of a tiny positive logit rounds to 0.5
        keep = seed > 0.5
        idx, seed = idx[keep], seed[keep]
    n = idx.size
    cpos = np.flatnonzero(seed >= threshold) if n > min_pixel else idx[:0]  # candidate seeds
    if cpos.size == 0:
        return torch.zeros((h, w), dtype=torch.int64), torch.zeros(0, dtype=torch.float32)
    cval = seed.take(cpos)
    e = flat[0:2].to(torch.float32).numpy().take(idx, axis=1)
    torch.tanh_(torch.from_numpy(e))
    e += grid.take(idx).view(np.float32).reshape(-1, 2).T  # (2, n) embeddings: the reference's tanh(.) + grid
    ex, ey = e[0], e[1]
    seg, gap = _SEG, _GAP
    starts = np.arange(0, n, seg)
    box = np.stack([np.fmax.reduceat(ex, starts), -np.fmin.reduceat(ex, starts),  # NaN ignored
                    np.fmax.reduceat(ey, starts), -np.fmin.reduceat(ey, starts)])
    edge = np.zeros(starts.size + 2, dtype=bool)
    sig = flat[2:2 + n_sigma].to(torch.float32).numpy()
    cut = _exp_cutoff("cpu")
    clustered = np.zeros(n, dtype=bool)
    inst = np.zeros(n, dtype=np.int32)
    n_left, next_id, overwrites = n, 1, False
    scores: list[float] = []
    pre, p, first = cpos[:0], 0, True
    while n_left > min_pixel:
        if p < pre.size and clustered[pre[p]]:
            rest = np.flatnonzero(~clustered.take(pre[p:]))
            p = p + int(rest[0]) if rest.size else pre.size
        if p == pre.size:  # the next `prefix` unclustered candidates in seed order (ties: row-major)
            if not first:
                alive = ~clustered.take(cpos)
                cpos, cval = cpos[alive], cval[alive]
                if cpos.size == 0:
                    break
            first = False
            m = min(prefix, cpos.size)
            rank = cval.view(np.int32)  # seeds are positive floats: their bits sort as they do
            sel = np.flatnonzero(rank >= np.partition(rank, rank.size - m)[rank.size - m])
            sel = sel[np.lexsort((idx.take(cpos.take(sel)), -rank.take(sel)))]
            pre, pre_val, p = cpos.take(sel), cval.take(sel), 0
            pre_s = torch.exp(torch.from_numpy(sig.take(idx.take(pre), axis=1) * np.float32(10))).numpy()
            continue
        i, value, sx, sy = pre[p], pre_val[p], pre_s[0, p], pre_s[-1, p]  # n_sigma 1: both axes
        p += 1
        clustered[i] = True  # a visited seed is clustered, in its proposal or not
        n_left -= 1
        cx, cy = ex[i], ey[i]
        fx, fy, rx, ry = float(cx), float(cy), _reach(float(sx)), _reach(float(sy))
        edge[1:-1] = (box > np.array([[fx - rx], [-fx - rx], [fy - ry], [-fy - ry]])).all(0)
        flips = np.flatnonzero(edge[1:] != edge[:-1]).tolist()  # runs of boxes met: [start, end) pairs
        spans: list[list[int]] = []
        for k in range(0, len(flips), 2):
            if spans and flips[k] - spans[-1][1] <= gap:
                spans[-1][1] = flips[k + 1]
            else:
                spans.append([flips[k], flips[k + 1]])
        tested, n_prop, n_new = [], 0, 0
        for b0, b1 in spans:
            lo, hi = b0 * seg, min(b1 * seg, n)
            passes = _test_np(ex[lo:hi], ey[lo:hi], cx, cy, sx, sy, cut)
            n_prop += np.count_nonzero(passes)
            n_new += np.count_nonzero(passes > clustered[lo:hi])
            tested.append((lo, hi, passes))
        accept = n_prop > min_pixel and 2 * n_new > n_prop
        if accept:
            # pixels clustered before in the proposal, besides the seed (an accepted seed is in it)
            overwrites = overwrites or n_prop > n_new + 1
            scores.append(float(value))
        for lo, hi, passes in tested:
            if accept:  # ids grow along the walk: the later instance overwrites
                held = inst[lo:hi]
                np.maximum(held, np.multiply(passes.view(np.uint8), next_id, dtype=np.int32), out=held)
            clustered[lo:hi] |= passes
        next_id += accept
        n_left -= n_new
    sc = np.asarray(scores, dtype=np.float32)
    if overwrites:  # ids left without pixels are dropped, the rest renumbered (as relabel)
        present = np.bincount(inst, minlength=next_id)[1:] > 0
        if not present.all():
            lut = np.zeros(next_id, dtype=np.int32)
            lut[1:][present] = np.arange(1, int(present.sum()) + 1)
            inst, sc = lut.take(inst), sc[present]
    out = np.zeros(h * w, dtype=np.int64)
    out[idx] = inst.astype(np.int64)
    return torch.from_numpy(out).view(h, w), torch.from_numpy(sc)


@torch.no_grad()
def cluster(prediction: torch.Tensor, n_sigma: int = 2, threshold: float = 0.94, min_pixel: int = 160,
            seed_channel: int = 0, prefix: int | None = None, direct_seeds: int = _DIRECT_SEEDS
            ) -> tuple[torch.Tensor, torch.Tensor]:
    """(2 + n_sigma + classes, H, W) raw network output of one image (on any device) ->
    (instance map (H, W) int64 on that device, 0 = background, ids 1..n in the order the
    instances were found; scores (n,) float32, the seed value of each). seed_channel picks
    the class. Same instances as `cluster_ref.cluster_reference`. A CPU map takes the
    sequential walk (_cluster_cpu), any other device the batched rounds (_cluster_batched).
    prefix (candidates ranked at a time; default 256 on the CPU, 512 batched) and
    direct_seeds (batched path: seeds tested on all foreground pixels before the e_x band
    index is built; also built for a round whose chain has half as many) only trade speed."""
    if n_sigma not in (1, 2):
        raise ValueError(f"n_sigma must be 1 or 2 (2-d embeddings), got {n_sigma}")
    if prediction.dim() != 3 or prediction.shape[0] < 3 + n_sigma + seed_channel:
        raise ValueError(f"prediction of shape {tuple(prediction.shape)} has no seed channel {seed_channel} "
                         f"after 2 + {n_sigma} embedding channels")
    if prediction.device.type == "cpu":
        return _cluster_cpu(prediction, n_sigma, threshold, min_pixel, seed_channel, prefix or 256)
    return _cluster_batched(prediction, n_sigma, threshold, min_pixel, seed_channel, prefix or 512, direct_seeds)


@torch.no_grad()
def _cluster_batched(prediction: torch.Tensor, n_sigma: int, threshold: float, min_pixel: int, seed_channel: int,
                     prefix: int = 512, direct_seeds: int = _DIRECT_SEEDS) -> tuple[torch.Tensor, torch.Tensor]:
    """`cluster` in batched rounds of tensor ops, a few host syncs per round and none per
    seed (any device; the path of non-CPU maps). Arguments are checked by `cluster`."""
    _, h, w = prediction.shape
    dev = prediction.device
    flat = prediction.detach().reshape(prediction.shape[0], -1)
    logit = flat[2 + n_sigma + seed_channel].to(torch.float32)  # fp16 / bf16 maps (autocast): float32
    idx, rows, cols = _foreground(logit.view(h, w))
    seed = torch.sigmoid(logit.index_select(0, idx))
    fg = seed > 0.5  # sigmoid of a tiny positive logit rounds to 0.5
    if not bool(fg.all()):
        idx, rows, cols, seed = idx[fg], rows[fg], cols[fg], seed[fg]
    n = int(idx.numel())
    cand = _nonzero(seed >= threshold) if n > min_pixel else idx[:0]
    if cand.numel() == 0:  # |F| <= min_pixel, or no seed can start an instance
        return (torch.zeros((h, w), dtype=torch.int64, device=dev),
                torch.zeros(0, dtype=torch.float32, device=dev))
    xs, ys = _grid_axes(h, w, dev)
    e = torch.tanh(flat[0:2].index_select(1, idx).to(torch.float32))
    e[0] += xs.index_select(0, cols)
    e[1] += ys.index_select(0, rows)  # (2, N) embeddings of the foreground pixels
    sig_rows = flat[2:2 + n_sigma]  # sigma is read at the seeds only
    cut = _exp_cutoff(dev)
    # candidate seeds (>= threshold), ranked by a unique integer key
    key = _keys(seed, idx, cand)
    # code: per pixel, _CLUSTERED once clustered (0 before); during a batch the bits of the
    # batch's seeds holding the pixel are added, seed j of the batch as 2^(22 - j), so the
    # float's exponent field names the first seed holding it (or _CLUSTERED an earlier one)
    code = torch.zeros(n, dtype=torch.float32, device=dev)
    acode = torch.zeros(n, dtype=torch.float32, device=dev)  # bits 2^j of the batch's accepted seeds
    inst = torch.zeros(n, dtype=torch.int64, device=dev)
    pow2_h = 2.0 ** np.arange(_MAX_BITS, dtype=np.float32)
    rbits_all = torch.from_numpy(pow2_h[::-1].copy()).to(dev)  # seed j of a batch: 2^(22 - j)
    lut = torch.zeros(_EXP_TOP + 1, dtype=torch.int64)  # exponent field -> instance id (0: none)
    index = None  # the e_x band index (see direct_seeds)
    n_left, tested, next_id = n, 0, 1
    scores: list[np.ndarray] = []
    done = False
    size = min(prefix, 256)
    first_round = True
    while not done:
        if not first_round:
            clustered = code.index_select(0, cand) >= _CLUSTERED
            if bool(clustered.all()):  # host sync: no candidate left
                break
            key.masked_fill_(clustered, -1)
        first_round = False
        m = min(size, int(cand.numel()))
        top = torch.topk(key, m)
        pre = cand.index_select(0, top.indices[top.values >= 0])
        m = int(pre.numel())  # host sync
        if m == 0:
            break
        ep = e[:, pre]
        cs = ep.T.contiguous()  # (M, 2) centres
        sp = sig_rows.index_select(1, idx.index_select(0, pre)).to(torch.float32)
        ss = torch.exp(sp * 10).T.expand(m, 2).contiguous()  # (M, 2) bandwidths (n_sigma 1: both axes)
        cov = _proposal_test(ep, cs, ss, cut) > 0
        cov.diagonal().fill_(True)  # a seed is marked clustered itself
        # a seed with a finite centre and bandwidth is in its own proposal (a = 0); others may not be
        own_ok = bool(torch.isfinite(ss).all()) and bool(torch.isfinite(cs).all())
        chain = _chain(cov.cpu().numpy(), m)  # host sync: the visited seeds of this prefix, in order
        size = min(prefix, max(256, 4 * len(chain)))
        if index is None and (tested + len(chain) > direct_seeds or 2 * len(chain) >= direct_seeds):
            # reorder the pixels by e_x bin; the candidates, their keys and this round's prefix
            # (the same pixels in the same order: keys are unique) are found again in the new order
            index = _BandIndex(e[0])
            perm = index.perm
            e, idx, seed = e.index_select(1, perm), idx.index_select(0, perm), seed.index_select(0, perm)
            cand = _nonzero(seed >= threshold)
            key = _keys(seed, idx, cand)
            if tested:
                code, inst = code.index_select(0, perm), inst.index_select(0, perm)
                key.masked_fill_(code.index_select(0, cand) >= _CLUSTERED, -1)
            pre = cand.index_select(0, torch.topk(key, m).indices)
        pre_seed = seed.index_select(0, pre).cpu().numpy()
        for b0 in range(0, len(chain), _MAX_BITS):
            ch_h = chain[b0:b0 + _MAX_BITS]
            ch = torch.as_tensor(ch_h, device=dev)
            k = len(ch_h)
            tested += k
            spix, c, s = pre.index_select(0, ch), cs.index_select(0, ch), ss.index_select(0, ch)
            rbits = rbits_all[:k]
            if index is None:
                groups = [(list(range(k)), 0, n)]
            else:
                lo_h, hi_h = index.band(c[:, 0], s[:, 0])
                groups = _groups(lo_h, hi_h)
            spans = _merge(groups)
            n_prop = torch.zeros(k, dtype=torch.float32, device=dev)
            tested_groups = []
            for g, a, b in groups:
                if len(g) == k:
                    passes = _proposal_test(e[:, a:b], c, s, cut)  # (k, b - a) 0 / 1
                    n_prop += passes.sum(1)
                    code[a:b] += rbits @ passes
                    tested_groups.append((None, a, b, passes))
                else:
                    gi = torch.as_tensor(g, device=dev)
                    passes = _proposal_test(e[:, a:b], c.index_select(0, gi), s.index_select(0, gi), cut)
                    n_prop.index_add_(0, gi, passes.sum(1))
                    code[a:b] += rbits.index_select(0, gi) @ passes
                    tested_groups.append((g, a, b, passes))
            if not own_ok:  # a seed is clustered at its turn even outside its own proposal (then it is
                # rejected: its bit changes no count but its own, and no instance)
                held = code.index_select(0, spix)
                code[spix] = held + torch.where(torch.remainder(torch.floor(held / rbits), 2) == 1, 0.0, rbits)
            cnt = torch.zeros(_EXP_TOP + 1, dtype=torch.int64, device=dev)
            for a, b in spans:  # the first seed of the batch clustering each pixel, and how many each takes
                cnt += torch.bincount(_exponent(code[a:b]), minlength=_EXP_TOP + 1)
            # the accept / stop rules on the host, on k numbers (one sync)
            cnt_h = cnt[_EXP_TOP - k:_EXP_TOP].cpu().numpy()[::-1].astype(np.int64)  # seed j: field 149 - j
            n_prop_h = n_prop.cpu().numpy().astype(np.int64)
            total_before = n_left - (np.cumsum(cnt_h) - cnt_h)
            alive = total_before > min_pixel
            stop = k if alive.all() else int(np.argmin(alive))
            accept = (n_prop_h > min_pixel) & (2 * (cnt_h - 1) > n_prop_h)  # cnt - 1: minus the seed itself
            accept[stop:] = False
            n_acc = int(accept.sum())
            if n_acc:
                wbits = torch.from_numpy(np.where(accept, pow2_h[:k], np.float32(0))).to(dev)  # accepted j: 2^j
                for g, a, b, passes in tested_groups:
                    acode[a:b] += (wbits if g is None else wbits[g]) @ passes
                lut[_EXP_BIAS:_EXP_BIAS + k] = torch.from_numpy(next_id + np.cumsum(accept) - 1)
                lut_d = lut.to(dev)
            clustered_from = float(2.0 ** (_MAX_BITS - stop))  # the bit of seed stop - 1 (or _CLUSTERED)
            for a, b in spans:
                if n_acc:
                    # the highest accepted bit is the last accepted proposal holding the pixel; ids
                    # grow along the chain, so it overwrites whatever the pixel held
                    torch.maximum(inst[a:b], lut_d.index_select(0, _exponent(acode[a:b])), out=inst[a:b])
                    acode[a:b] = 0
                code[a:b].ge_(clustered_from).mul_(_CLUSTERED)
            n_left -= int(cnt_h[:stop].sum())
            scores.append(pre_seed[np.asarray(ch_h)[accept]])
            next_id += n_acc
            if stop < k:
                done = True
                break
    sc = torch.from_numpy(np.concatenate(scores).astype(np.float32) if scores else np.zeros(0, np.float32)).to(dev)
    inst, sc = relabel(inst, sc)
    return _scatter(h * w, idx, inst).view(h, w), sc


@torch.no_grad()
def cluster_classes(prediction: torch.Tensor, n_sigma: int, num_classes: int, threshold: float = 0.94,
                    min_pixel: int = 160) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """One (instance map, scores) per class seed channel (each class clustered on its own)."""
    return [cluster(prediction, n_sigma, threshold, min_pixel, seed_channel=c) for c in range(num_classes)]
