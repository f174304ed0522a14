"""Spatial Embeddings inference: the raw (2 + n_sigma + classes, H, W) map -> instances
(shared/spec/spatial_embeddings.md §2), the same instances as the specified greedy
procedure (cluster_ref.cluster_reference), computed in a few batched rounds.

Why rounds give the same result. The greedy procedure visits seeds in descending seed
order among unclustered pixels, and every visited seed marks its whole proposal clustered,
accepted or not. So the sequence of visited seeds depends only on which candidate pixels
(seed >= threshold) fall in which proposals, never on the accept decisions.

A round takes the first still-unclustered candidates in seed order (ties: row-major, as
argmax; at most `prefix`, by top-k on a unique integer key), computes their mutual
coverage (one prefix x prefix tensor op) and reads off the chain of visited seeds on the
host: the first candidate, then the first one not covered by an earlier chain member, ...
(exact inside the prefix; a prefix fully covered ends the round). The chain is processed
in batches of up to 24 seeds: each batch's proposals are tested as tensor ops on the
foreground pixels of each seed's e_x band only (pixels kept ordered by e_x bin, so a band
is a slice; a pixel outside it cannot pass the test), and per pixel the set of the batch's
seeds holding it becomes a 24-bit code (a matmul with powers of two). From the codes: the
first seed clustering each pixel, so every seed's unclustered count at its turn (the
accept rule: more than min_pixel pixels, more than half unclustered; the stop rule: at
most min_pixel unclustered) and, for the instance map, the last accepted proposal holding
each pixel (ids grow along the chain). Host syncs: a few per round and batch, none per seed.

Foreground masking comes first (seed logit > 0 is a superset of sigmoid > 0.5), so tanh,
sigmoid and the grid are evaluated on the foreground pixels only, with the same
elementwise float32 arithmetic as the full-map reference.
"""

from __future__ import annotations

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
    present = torch.zeros(len(scores) + 1, dtype=torch.bool, device=instance_map.device)
    present[instance_map.reshape(-1)] = True
    present[0] = False
    keep = present.nonzero().reshape(-1)
    lut = torch.zeros(len(scores) + 1, dtype=torch.int64, device=instance_map.device)
    lut[keep] = torch.arange(1, len(keep) + 1, device=instance_map.device)
    return lut[instance_map], scores.to(instance_map.device)[keep - 1]


def _proposal_test(e: torch.Tensor, c: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
    """e (2, N) embeddings, c (K, 2) centres, s (K, 2) bandwidths -> (K, N) float32, 1 where
    exp(-sum_axis s (e - c)^2) > 0.5 and 0 elsewhere, with the reference's float32
    arithmetic (x * x is what pow(x, 2) computes; the sum of two terms is a + b). The
    exponent is clamped at 1 first (exp(-1) < 0.5: no decision changes, and exp never has
    to produce the slow denormals of far pixels); sign(d - 0.5) is exact near 0.5."""
    a = e[None, 0] - c[:, 0:1]
    a.mul_(a).mul_(s[:, 0:1])
    b = e[None, 1] - c[:, 1:2]
    b.mul_(b).mul_(s[:, 1:2])
    a.add_(b).clamp_(max=1.0).neg_().exp_()
    return a.sub_(0.5).sign_().clamp_(min=0.0)


def _proposals(e: torch.Tensor, c: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
    """The same test as (K, N) bool."""
    return _proposal_test(e, c, s) > 0


_MAX_BITS = 24  # seeds per batch: their bit codes are exact float32 sums


def _high_bit(x: torch.Tensor) -> torch.Tensor:
    """Index of the highest set bit of positive int64 values below 2^53 (0 for 0)."""
    return (torch.frexp(x.to(torch.float64)).exponent - 1).clamp(min=0).to(torch.int64)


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


_BINS = 16384  # e_x bins of the band index


def _band(bin_of, starts: torch.Tensor, ends: torch.Tensor, cx: torch.Tensor, sx: torch.Tensor):
    """Per seed, the [lo, hi) range of the binned pixels that can pass its test: the x term
    alone must stay below the clamp, s_x (e_x - c_x)^2 < 1, so |e_x - c_x| < 1 / sqrt(s_x);
    widened by a relative and absolute margin and one bin each side (the exact test follows)."""
    r = torch.nan_to_num(torch.rsqrt(sx.to(torch.float64)), nan=float("inf"), posinf=float("inf")) * 1.001 + 1e-6
    c = cx.to(torch.float64)
    b_lo = (bin_of(c - r) - 1).clamp(0, _BINS - 1)
    b_hi = (bin_of(c + r) + 1).clamp(0, _BINS - 1)
    return starts[b_lo], ends[b_hi]


def _groups(lo: list[int], hi: list[int], slack: int = 4096) -> list[tuple[list[int], int, int]]:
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
    return (torch.frexp(x.to(torch.float32)).exponent - 1).clamp(min=0).to(torch.int64)


@torch.no_grad()
def cluster(prediction: torch.Tensor, n_sigma: int = 2, threshold: float = 0.94, min_pixel: int = 160,
            seed_channel: int = 0, prefix: int = 512) -> tuple[torch.Tensor, torch.Tensor]:
    """(2 + n_sigma + classes, H, W) raw network output of one image (on any device) ->
    (instance map (H, W) int64 on that device, 0 = background, ids 1..n in the order the
    instances were found; scores (n,) float32, the seed value of each). seed_channel picks
    the class. Same instances as `cluster_ref.cluster_reference`. prefix (candidates per
    round) only trades speed."""
    if n_sigma not in (1, 2):
        raise ValueError(f"n_sigma must be 1 or 2 (2-d embeddings), got {n_sigma}")
    if prediction.dim() != 3 or prediction.shape[0] < 3 + n_sigma + seed_channel:
        raise ValueError(f"prediction of shape {tuple(prediction.shape)} has no seed channel {seed_channel} "
                         f"after 2 + {n_sigma} embedding channels")
    _, h, w = prediction.shape
    dev = prediction.device
    flat = prediction.reshape(prediction.shape[0], -1).to(torch.float32)  # fp16 / bf16 maps (autocast)
    logit = flat[2 + n_sigma + seed_channel]
    idx = (logit > 0).nonzero().reshape(-1)
    seed = torch.sigmoid(logit.index_select(0, idx))
    fg = (seed > 0.5).nonzero().reshape(-1)
    idx, seed = idx.index_select(0, fg), seed.index_select(0, fg)
    n = int(idx.numel())
    if n <= min_pixel:
        return (torch.zeros((h, w), dtype=torch.int64, device=dev),
                torch.zeros(0, dtype=torch.float32, device=dev))
    if not bool((seed >= threshold).any()):  # no seed can start an instance
        return (torch.zeros((h, w), dtype=torch.int64, device=dev),
                torch.zeros(0, dtype=torch.float32, device=dev))
    xs, ys = _grid_axes(h, w, dev)
    e = torch.tanh(flat[0:2].index_select(1, idx))
    e[0] += xs.index_select(0, idx % w)
    e[1] += ys.index_select(0, idx // w)  # (2, N) embeddings of the foreground pixels
    # band index: the foreground pixels are kept ordered by e_x bin (a seed's band is a slice)
    lo_x, hi_x = float(e[0].min()), float(e[0].max())
    scale = (_BINS - 1) / max(hi_x - lo_x, 1e-12)

    def bin_of(v):
        return ((v.to(torch.float64) - lo_x) * scale).floor().clamp(0, _BINS - 1).to(torch.int64)

    bins = bin_of(e[0])
    perm = torch.sort(bins.to(torch.int16), stable=True).indices
    counts = torch.bincount(bins, minlength=_BINS)
    ends = torch.cumsum(counts, 0)
    starts = ends - counts
    inv = torch.empty_like(perm)
    inv[perm] = torch.arange(n, device=dev)
    # candidate seeds (>= threshold) ranked by a unique integer key: the seed's float32 bits
    # (monotonic for positive floats), ties broken by row-major order (argmax's order)
    cand = (seed >= threshold).nonzero().reshape(-1)
    key = (seed[cand].view(torch.int32).to(torch.int64) << 32) + ((1 << 32) - 1 - cand)
    cand = inv[cand]  # positions in the band order
    e = e.index_select(1, perm)
    idx, seed = idx.index_select(0, perm), seed.index_select(0, perm)
    sig = flat[2:2 + n_sigma].index_select(1, idx)
    if n_sigma == 1:
        sig = sig.expand(2, n)
    unclustered = torch.ones(n, dtype=torch.bool, device=dev)
    n_left = n
    inst = torch.zeros(n, dtype=torch.int64, device=dev)
    code_f = torch.zeros(n, dtype=torch.float32, device=dev)  # per batch: bit set of the seeds holding p
    scores: list[torch.Tensor] = []
    next_id = 1
    done = False
    size = min(prefix, 256)
    while not done:
        live = unclustered[cand]
        key = torch.where(live, key, -1)
        m = min(size, int(cand.numel()))
        if m == 0:
            break
        top = torch.topk(key, m)
        pre = cand[top.indices[top.values >= 0]]
        m = int(pre.numel())  # host sync
        if m == 0:
            break
        cs = e[:, pre].T.contiguous()  # (M, 2) centres
        ss = torch.exp(sig[:, pre] * 10).T.contiguous()  # (M, 2) bandwidths
        cov = _proposals(e[:, pre], cs, ss)
        cov |= torch.eye(m, dtype=torch.bool, device=dev)  # a seed is marked clustered itself
        chain = _chain(cov.cpu().numpy(), m)  # host sync: the visited seeds of this prefix, in order
        size = min(prefix, max(256, 4 * len(chain)))
        for b0 in range(0, len(chain), _MAX_BITS):
            ch = torch.as_tensor(chain[b0:b0 + _MAX_BITS], device=dev)
            k = len(ch)
            spix, c, s = pre[ch], cs[ch], ss[ch]
            lo, hi = _band(bin_of, starts, ends, c[:, 0], s[:, 0])
            lo_h, hi_h = lo.tolist(), hi.tolist()  # host sync
            groups = _groups(lo_h, hi_h)
            spans = _merge(groups)
            bits = torch.pow(2.0, torch.arange(k, device=dev, dtype=torch.float32))
            n_prop = torch.zeros(k, dtype=torch.int64, device=dev)
            for g, a, b in groups:
                gi = torch.as_tensor(g, device=dev)
                passes = _proposal_test(e[:, a:b], c[gi], s[gi])  # (|g|, b - a) 0 / 1
                n_prop[gi] = passes.sum(1).to(torch.int64)
                code_f[a:b] += passes.T @ bits[gi]
            seed_bits = 1 << torch.arange(k, device=dev, dtype=torch.int32)
            code_f[spix] += torch.where(code_f[spix].to(torch.int32) & seed_bits != 0, 0, seed_bits).to(torch.float32)
            cnt = torch.zeros(k + 1, dtype=torch.int64, device=dev)
            firsts = []
            for a, b in spans:  # the first seed of the batch clustering each pixel, and how many each takes
                cov_i = code_f[a:b].to(torch.int32)
                fi = torch.where(cov_i != 0, _bit_index(cov_i & -cov_i), k)
                firsts.append(fi)
                cnt += torch.bincount(torch.where(unclustered[a:b], fi, k), minlength=k + 1)
            cnt = cnt[:k]
            total_before = n_left - (torch.cumsum(cnt, 0) - cnt)
            n_unc = cnt - 1  # minus the seed itself, marked clustered before its proposal
            alive = total_before > min_pixel
            stop = k if bool(alive.all()) else int(alive.to(torch.int8).argmin())  # host sync
            alive[stop:] = False
            accept = (n_prop > min_pixel) & (2 * n_unc > n_prop) & alive
            ids = next_id + torch.cumsum(accept.to(torch.int64), 0) - 1
            acc_mask = int((accept.to(torch.int64) << torch.arange(k, device=dev)).sum())
            for (a, b), fi in zip(spans, firsts):
                code_i = code_f[a:b].to(torch.int32)
                # the proposal bits alone (the forced seed bits are never in an accepted proposal's
                # count: a seed outside its own proposal is rejected or already holds the bit)
                acc = code_i & acc_mask
                inst[a:b] = torch.where(acc != 0, ids[_bit_index(acc)], inst[a:b])  # last accepted wins
                unclustered[a:b] &= fi >= stop
                code_f[a:b] = 0
            n_left -= int(cnt[:stop].sum())
            scores.append(seed[spix[accept]])
            next_id = int(ids[-1]) + 1
            if stop < k:
                done = True
                break
    sc = torch.cat(scores) if scores else torch.zeros(0, dtype=torch.float32, device=dev)
    inst, sc = relabel(inst, sc)
    out = torch.zeros(h * w, dtype=torch.int64, device=dev)
    out[idx] = inst
    return out.view(h, w), sc


@torch.no_grad()
def cluster_classes(prediction: torch.Tensor, n_sigma: int, num_classes: int, threshold: float = 0.94,
                    min_pixel: int = 160) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """One (instance map, scores) per class seed channel (each class clustered on its own)."""
    return [cluster(prediction, n_sigma, threshold, min_pixel, seed_channel=c) for c in range(num_classes)]
