"""PointTrack's published Spatial Embeddings checkpoint (`best_seed_model.pthCar`) ->
motskit SE segmenter (shared/spec/spatial_embeddings.md §4), strictly.

motskit's BranchedERFNet uses the published module names, so the mapping is the identity
after `module.`; every published tensor must be used, every motskit tensor filled
(BatchNorm's num_batches_tracked is optional), shapes equal. n_sigma and the class count are
read from the decoders' output convolutions.
"""

from __future__ import annotations

import dataclasses

import torch

from motskit.models.solov2.convert import load_strict
from motskit.models.spatial_embeddings.config import SEConfig
from motskit.models.spatial_embeddings.network import BranchedERFNet

DEFAULT_CLASSES = {1: ("car",), 2: ("car", "pedestrian")}


def is_se_state(state: dict) -> bool:
    return any(k.startswith("encoder.") for k in state) and any(k.startswith("decoders.") for k in state)


def infer_se_config(state: dict[str, torch.Tensor], where: str = "checkpoint",
                    overrides: dict | None = None) -> SEConfig:
    def need(k):
        if k not in state:
            raise ValueError(f"{where}: missing tensor {k!r} (is this a Spatial Embeddings checkpoint?)")
        return state[k]

    n_dec = len({k.split(".")[1] for k in state if k.startswith("decoders.")})
    if n_dec != 2:
        raise ValueError(f"{where}: {n_dec} decoders; motskit reads the two-branch model "
                         "(offsets + sigma, seeds)")
    first = need("decoders.0.output_conv.weight").shape[1]
    n_cls = need("decoders.1.output_conv.weight").shape[1]
    n_sigma = first - 2
    if n_sigma not in (1, 2):
        raise ValueError(f"{where}: first decoder has {first} outputs; expected 2 offsets + 1 or 2 sigmas")
    kw = dict(n_sigma=n_sigma, classes=DEFAULT_CLASSES.get(n_cls, tuple(f"class{i}" for i in range(n_cls))))
    kw.update(overrides or {})
    if len(tuple(kw["classes"])) != n_cls:
        raise ValueError(f"{where}: {n_cls} seed channel(s) but classes {tuple(kw['classes'])}")
    return dataclasses.replace(SEConfig(), **kw)


def convert_se_state(state: dict[str, torch.Tensor], where: str = "checkpoint",
                     overrides: dict | None = None) -> tuple[BranchedERFNet, SEConfig]:
    """Published SE state dict (module. prefix removed) -> (loaded network, config)."""
    cfg = infer_se_config(state, where, overrides)
    net = BranchedERFNet(cfg.outputs)
    load_strict(net, state, f"{where} (Spatial Embeddings)")
    return net.eval(), cfg
