"""PointTrack's embedding network (spec §2) with global pooling over any point count.

Per-point layers are 1x1 Conv1d + LeakyReLU (with BatchNorm where the spec has it). The
average / max / attention pools are global and take a padding mask, so any number of
points works (PointTrack's fixed-kernel pools carry no weights, so its weights would load).
Output: a 32-d embedding, not L2-normalised (distances are Euclidean on raw vectors).

`EmbeddingModel` holds the category-aware variants: one network per class (ModuleDict,
the seed paper's choice) or one network conditioned on a one-hot class input. On held-out
synthetic crossing sequences (same data, same 12.5-minute CPU budget, width 0.25, 128 + 64
points; configs/embed_synth_cpu*.yaml) per-class networks did better: 35 ID switches
(AssA 0.795) against 38 (0.762) for the val-selected checkpoints and 32 (0.820) against 42
(0.763) for the last ones, with 123 (0.575) for geometry only (PointTrack's association).
"""

from __future__ import annotations

import torch
from torch import nn

from motskit.models.pointtrack.config import EmbedderConfig, NetworkConfig


def _stream(channels: list[int], bn: bool, slope: float) -> nn.Sequential:
    layers: list[nn.Module] = []
    for cin, cout in zip(channels[:-1], channels[1:]):
        layers.append(nn.Conv1d(cin, cout, 1))
        if bn:
            layers.append(nn.BatchNorm1d(cout))
        layers.append(nn.LeakyReLU(slope))
    return nn.Sequential(*layers)


def masked_avg(x: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """(B, C, P), (B, P) bool -> (B, C) mean over valid points (0 when none)."""
    if mask is None:
        return x.mean(2)
    m = mask[:, None, :].to(x.dtype)
    return (x * m).sum(2) / m.sum(2).clamp(min=1.0)


def masked_max(x: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """(B, C, P) -> (B, C) max over valid points (0 when none)."""
    if mask is None:
        return x.amax(2)
    out = x.masked_fill(~mask[:, None, :], float("-inf")).amax(2)
    return torch.where(mask.any(1)[:, None], out, torch.zeros_like(out))


class PointTrackNet(nn.Module):
    """fg (B, P, 5) [BGR, dv, du], env (B, Q, 8) [BGR, dv, du, code3], box (B, box_dim)
    [, cls (B, num_classes) one-hot] -> (B, emb_dim)."""

    def __init__(self, emb_dim: int = 32, box_dim: int = 64, num_classes: int = 0, negative_slope: float = 0.01,
                 width: float = 1.0):
        super().__init__()
        s = negative_slope
        self.num_classes = num_classes

        def c(n):  # hidden widths scale with `width` (1.0: the spec's network)
            return max(4, int(round(n * width)))

        self.fg_offset = _stream([2, c(64), c(128), c(256)], True, s)
        self.fg_colour = _stream([3, c(64), c(128), c(256)], True, s)
        f = 2 * c(256)
        self.head_avg = _stream([f, c(256), c(512)], True, s).append(nn.Conv1d(c(512), c(64), 1)).append(nn.LeakyReLU(s))
        self.head_max = _stream([f, c(256), c(512)], True, s).append(nn.Conv1d(c(512), c(64), 1)).append(nn.LeakyReLU(s))
        self.attention = nn.Conv1d(2 * c(64), 1, 1)
        self.env_offset = _stream([2, c(64), c(128), c(128)], False, s)
        self.env_colour = _stream([3, c(64), c(128), c(256)], False, s)
        self.env_category = _stream([3, c(64), c(128), c(128)], False, s)
        e = 2 * c(128) + c(256)
        self.env_fusion = _stream([e, c(256), c(512), c(256)], False, s)
        self.fusion = nn.Sequential(nn.Linear(2 * c(64) + f + c(256) + box_dim + num_classes, c(256)),
                                    nn.LeakyReLU(s), nn.Linear(c(256), emb_dim))

    @classmethod
    def from_config(cls, cfg: NetworkConfig) -> "PointTrackNet":
        return cls(cfg.emb_dim, cfg.box_dim, cfg.num_classes, cfg.negative_slope, cfg.width)

    def forward(self, fg, env, box, fg_mask=None, env_mask=None, cls=None) -> torch.Tensor:
        fg = fg.transpose(1, 2)  # (B, 5, P)
        env = env.transpose(1, 2)  # (B, 8, Q)
        feat = torch.cat([self.fg_offset(fg[:, 3:5]), self.fg_colour(fg[:, 0:3])], dim=1)  # (B, 512, P)
        a = self.head_avg(feat)
        b = self.head_max(feat)
        att = self.attention(torch.cat([a, b], dim=1))[:, 0]  # (B, P)
        if fg_mask is not None:
            att = att.masked_fill(~fg_mask, float("-inf"))
        w = torch.softmax(att, dim=1)
        if fg_mask is not None:
            w = torch.nan_to_num(w, nan=0.0)
        att_feat = torch.bmm(feat, w[:, :, None])[:, :, 0]  # (B, 512)
        e = torch.cat([self.env_offset(env[:, 3:5]), self.env_colour(env[:, 0:3]),
                       self.env_category(env[:, 5:8])], dim=1)  # (B, 512, Q)
        e = masked_max(self.env_fusion(e), env_mask)
        parts = [masked_avg(a, fg_mask), masked_max(b, fg_mask), att_feat, e, box]
        if self.num_classes:
            if cls is None:
                raise ValueError("a class-conditioned network needs the one-hot class input")
            parts.append(cls.to(box.dtype))
        return self.fusion(torch.cat(parts, dim=1))


class EmbeddingModel(nn.Module):
    """Category-aware embedding: per-class networks or one class-conditioned network.

    forward(fg, env, box, classes (B,) KITTI class ids) -> (B, emb_dim); objects of a class
    outside `class_ids` (e.g. ignore regions) get zeros."""

    def __init__(self, cfg: EmbedderConfig, class_ids: list[int]):
        super().__init__()
        self.mode = cfg.mode
        self.class_ids = [int(c) for c in class_ids]
        self.emb_dim = cfg.net.emb_dim
        if cfg.mode == "per_class":
            self.nets = nn.ModuleDict({str(c): PointTrackNet(cfg.net.emb_dim, cfg.net.box_dim, 0,
                                                             cfg.net.negative_slope, cfg.net.width)
                                       for c in self.class_ids})
        else:
            self.net = PointTrackNet(cfg.net.emb_dim, cfg.net.box_dim, len(self.class_ids), cfg.net.negative_slope,
                                     cfg.net.width)

    def forward(self, fg, env, box, classes, fg_mask=None, env_mask=None) -> torch.Tensor:
        classes = classes.to(torch.int64)
        out = fg.new_zeros((fg.shape[0], self.emb_dim))
        if self.mode == "per_class":
            for c in self.class_ids:
                idx = (classes == c).nonzero().reshape(-1)
                if len(idx) == 0:
                    continue
                sub = [None if t is None else t[idx] for t in (fg_mask, env_mask)]
                out[idx] = self.nets[str(c)](fg[idx], env[idx], box[idx], sub[0], sub[1]).to(out.dtype)  # autocast
            return out
        ids = torch.tensor(self.class_ids, device=classes.device)
        hit = classes[:, None] == ids[None, :]
        known = hit.any(1)
        if not known.any():
            return out
        idx = known.nonzero().reshape(-1)
        sub = [None if t is None else t[idx] for t in (fg_mask, env_mask)]
        out[idx] = self.net(fg[idx], env[idx], box[idx], sub[0], sub[1], cls=hit[idx].to(fg.dtype)).to(out.dtype)
        return out
