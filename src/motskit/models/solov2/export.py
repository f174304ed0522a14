"""ONNX export of the SOLOv2 network (backbone, neck, heads) and onnxruntime inference.

The graph maps a normalised [B, 3, H, W] batch to the 11 raw outputs (5 category logit
maps, 5 kernel maps, mask features); the post-processing (points NMS, Matrix NMS, mask
resizing) stays in torch and runs on the ONNX outputs exactly as on torch's. The config is
stored in the model's metadata (`motskit_solov2_config`), so an .onnx file is self-contained.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from motskit.fileio import atomic_write
from motskit.config import from_dict, to_dict
from motskit.models.solov2.config import SOLOv2Config
from motskit.models.solov2.model import SOLOv2, SOLOv2Output, keep_ratio_size, preprocess_images
from motskit.models.solov2.postprocess import postprocess

NUM_LEVELS = 5
OUTPUT_NAMES = ([f"cate_{i}" for i in range(NUM_LEVELS)] + [f"kernel_{i}" for i in range(NUM_LEVELS)]
                + ["mask_feats"])
META_KEY = "motskit_solov2_config"


class _Flat(nn.Module):
    def __init__(self, model: SOLOv2):
        super().__init__()
        self.model = model

    def forward(self, images):
        o = self.model(images)
        return (*o.cate_preds, *o.kernel_preds, o.mask_feats)


def input_size_for(cfg: SOLOv2Config, frame_h: int, frame_w: int) -> tuple[int, int]:
    """Padded network input (H, W) for frames of frame_h x frame_w (1242x375 KITTI -> 256x768
    for the light scale)."""
    h, w = keep_ratio_size(frame_h, frame_w, cfg.test_scale)
    return -(-h // 32) * 32, -(-w // 32) * 32


def export_onnx(model: SOLOv2, path, height: int, width: int, opset: int = 17,
                dynamic_batch: bool = True) -> Path:
    """Write `model` as ONNX for inputs [B, 3, height, width] (B dynamic when asked)."""
    import onnx

    if height % 32 or width % 32:
        raise ValueError(f"ONNX input size {height}x{width} must be divisible by 32")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    model = model.eval()
    dummy = torch.zeros(1, 3, height, width, device=model.device)
    axes = {n: {0: "batch"} for n in ["images", *OUTPUT_NAMES]} if dynamic_batch else None
    with atomic_write(path) as tmp, torch.no_grad(), warnings.catch_warnings():
        # the TorchScript exporter (dynamo=False: no onnxscript dependency) warns it is legacy
        warnings.simplefilter("ignore", DeprecationWarning)
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        torch.onnx.export(_Flat(model), (dummy,), str(tmp), dynamo=False, input_names=["images"],
                          output_names=OUTPUT_NAMES, opset_version=opset, dynamic_axes=axes,
                          do_constant_folding=True)
        proto = onnx.load(str(tmp))
        entry = proto.metadata_props.add()
        entry.key, entry.value = META_KEY, json.dumps(to_dict(model.config))
        onnx.save(proto, str(tmp))
    return path


def outputs_to_solov2(outputs, device="cpu") -> SOLOv2Output:
    """The 11 ONNX outputs (in OUTPUT_NAMES order) -> SOLOv2Output of torch tensors."""
    t = [torch.as_tensor(np.asarray(o), device=device) for o in outputs]
    return SOLOv2Output(t[:NUM_LEVELS], t[NUM_LEVELS:2 * NUM_LEVELS], t[2 * NUM_LEVELS])


class ONNXSegmenter:
    """onnxruntime SOLOv2: the same preprocess and post-processing as `SOLOv2.predict`."""

    def __init__(self, path, providers: list[str] | None = None, threads: int | None = None):
        import onnxruntime as ort

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such ONNX model")
        opts = ort.SessionOptions()
        if threads:
            opts.intra_op_num_threads = threads
        self.session = ort.InferenceSession(str(path), opts, providers=providers or ["CPUExecutionProvider"])
        meta = self.session.get_modelmeta().custom_metadata_map
        if META_KEY not in meta:
            raise ValueError(f"{path}: no {META_KEY} metadata; export it with `motskit export onnx`")
        self.config = from_dict(SOLOv2Config, json.loads(meta[META_KEY]), f"{path}: metadata")
        shape = self.session.get_inputs()[0].shape
        self.input_hw = (int(shape[2]), int(shape[3]))

    def __call__(self, batch) -> SOLOv2Output:
        x = batch.detach().cpu().numpy() if isinstance(batch, torch.Tensor) else np.asarray(batch)
        return outputs_to_solov2(self.session.run(OUTPUT_NAMES, {"images": x.astype(np.float32)}))

    def preprocess(self, images):
        """As SOLOv2.preprocess, then zero-padded to the exported input size."""
        batch, metas = preprocess_images(images, self.config, "cpu")
        h, w = self.input_hw
        if batch.shape[2] > h or batch.shape[3] > w:
            raise ValueError(f"frames need a {batch.shape[2]}x{batch.shape[3]} input but the ONNX model "
                             f"takes {h}x{w}; re-export with --image-size set to these frames")
        batch = F.pad(batch, (0, w - batch.shape[3], 0, h - batch.shape[2]))
        for m in metas:
            m["pad_shape"] = (h, w)
        return batch, metas

    def predict(self, images, disjoint: bool = True, min_score: float = 0.0):
        batch, metas = self.preprocess(images)
        o = self(batch)
        return postprocess(o.cate_preds, o.kernel_preds, o.mask_feats, metas, self.config, disjoint=disjoint,
                           min_score=min_score)
