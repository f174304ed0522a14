"""`motskit export onnx --weights CKPT --out model.onnx`: the SOLOv2 network to ONNX."""

from __future__ import annotations


def run_onnx(args) -> int:
    import numpy as np
    import torch

    from motskit.models.solov2 import load_segmenter
    from motskit.models.solov2.export import ONNXSegmenter, export_onnx, input_size_for

    try:
        fw, fh = (int(v) for v in args.image_size.lower().split("x"))
    except ValueError:
        raise ValueError(f"--image-size expects WIDTHxHEIGHT, got {args.image_size!r}") from None
    model = load_segmenter(args.weights, "cpu")
    h, w = input_size_for(model.config, fh, fw)
    export_onnx(model, args.out, h, w, opset=args.opset)
    # check: onnxruntime reproduces torch on a random input
    x = torch.randn(1, 3, h, w, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        ref = model(x)
    got = ONNXSegmenter(args.out)(x)
    err = max(float((a - b).abs().max()) for a, b in zip(
        [*ref.cate_preds, *ref.kernel_preds, ref.mask_feats], [*got.cate_preds, *got.kernel_preds, got.mask_feats]))
    if not args.quiet:
        print(f"exported {args.weights} -> {args.out}: input [B, 3, {h}, {w}] (frames {fw}x{fh}), "
              f"opset {args.opset}; max |onnxruntime - torch| = {err:.2e}")
    return 0 if np.isfinite(err) else 1


def register(sub) -> None:
    p = sub.add_parser("export", help="export a model (SOLOv2 segmenter to ONNX)",
                       description="Export a model for other runtimes. FORMAT onnx: the SOLOv2 backbone, "
                                   "neck and heads (post-processing stays in motskit), checked against torch "
                                   "with onnxruntime on a random input.")
    esub = p.add_subparsers(dest="format", metavar="FORMAT", required=True)
    o = esub.add_parser("onnx", help="SOLOv2 backbone+neck+heads to ONNX (post-processing stays in motskit)",
                        description="Export a motskit SOLOv2 checkpoint's network to ONNX for one frame "
                                    "size, then compare onnxruntime with torch on a random input (the "
                                    "largest absolute difference is printed; exit 1 if not finite).")
    o.add_argument("--weights", required=True, help="motskit SOLOv2 checkpoint")
    o.add_argument("--out", required=True, help="output .onnx path")
    o.add_argument("--image-size", default="1242x375",
                   help="WIDTHxHEIGHT of the frames; the input is their test-scale resize padded to /32")
    o.add_argument("--opset", type=int, default=17, help="ONNX opset version (default 17)")
    o.add_argument("--quiet", action="store_true", help="print nothing on success")
    o.set_defaults(func=run_onnx)
