"""`motskit convert --from pointtrack` on state dicts built with the published key names and
shapes (spec spatial_embeddings.md §4), written the way PointTrack saves them."""

import numpy as np
import pytest
import torch

from motskit.cli.main import main
from motskit.models import load_segmenter
from motskit.models.pointtrack import load_embedder
from motskit.models.pointtrack.convert import convert_pointtrack_file, kind_of, published_state


def _bn(sd, name, c, g):
    sd[f"{name}.weight"] = torch.rand(c, generator=g) + 0.5
    sd[f"{name}.bias"] = torch.randn(c, generator=g) * 0.1
    sd[f"{name}.running_mean"] = torch.randn(c, generator=g) * 0.1
    sd[f"{name}.running_var"] = torch.rand(c, generator=g) + 0.5
    sd[f"{name}.num_batches_tracked"] = torch.tensor(100)


def _conv(sd, name, shape, g):
    """Conv2d weight (out, in, kh, kw) and bias (out,)."""
    sd[f"{name}.weight"] = torch.randn(shape, generator=g) * 0.05
    sd[f"{name}.bias"] = torch.randn(shape[0], generator=g) * 0.05


def published_se_state(seed=0, n_sigma=2, n_cls=1):
    """SE keys of the spec: encoder.initial_block, encoder.layers.{0..14} (0, 6 downsamplers),
    encoder.output_conv, decoders.{0,1}.layers.{0..5} (0, 3 upsamplers), decoders.{i}.output_conv."""
    g = torch.Generator().manual_seed(seed)
    sd = {}

    def down(name, cin, cout):
        _conv(sd, f"{name}.conv", (cout - cin, cin, 3, 3), g)
        _bn(sd, f"{name}.bn", cout, g)

    def nb(name, c):
        for conv, k in (("conv3x1_1", (3, 1)), ("conv1x3_1", (1, 3)), ("conv3x1_2", (3, 1)), ("conv1x3_2", (1, 3))):
            _conv(sd, f"{name}.{conv}", (c, c, *k), g)
        _bn(sd, f"{name}.bn1", c, g)
        _bn(sd, f"{name}.bn2", c, g)

    down("encoder.initial_block", 3, 16)
    down("encoder.layers.0", 16, 64)
    for i in range(1, 6):
        nb(f"encoder.layers.{i}", 64)
    down("encoder.layers.6", 64, 128)
    for i in range(7, 15):
        nb(f"encoder.layers.{i}", 128)
    _conv(sd, "encoder.output_conv", (2 + n_sigma + n_cls, 128, 1, 1), g)
    for d, n_out in enumerate((2 + n_sigma, n_cls)):
        p = f"decoders.{d}"
        for i, (cin, cout) in ((0, (128, 64)), (3, (64, 16))):
            sd[f"{p}.layers.{i}.conv.weight"] = torch.randn((cin, cout, 3, 3), generator=g) * 0.05  # (in, out, k, k)
            sd[f"{p}.layers.{i}.conv.bias"] = torch.randn(cout, generator=g) * 0.05
            _bn(sd, f"{p}.layers.{i}.bn", cout, g)
        for i, c in ((1, 64), (2, 64), (4, 16), (5, 16)):
            nb(f"{p}.layers.{i}", c)
        sd[f"{p}.output_conv.weight"] = torch.randn((16, n_out, 2, 2), generator=g) * 0.05
        sd[f"{p}.output_conv.bias"] = torch.randn(n_out, generator=g) * 0.05
    return {f"module.{k}": v for k, v in sd.items()}


def published_embedder_state(seed=0):
    """Embedding keys of the spec (after module.point_feat.)."""
    g = torch.Generator().manual_seed(seed)
    sd = {}

    def conv1d(name, cin, cout, bn):
        sd[f"{name}.weight"] = torch.randn((cout, cin, 1), generator=g) * 0.05
        sd[f"{name}.bias"] = torch.randn(cout, generator=g) * 0.05
        if bn:
            _bn(sd, f"{name}_bn", cout, g)

    for names, dims in ((("conv1", "conv2", "conv3"), (2, 64, 128, 256)), (("e_conv1", "e_conv2", "e_conv3"), (3, 64, 128, 256)),
                        (("conv4", "conv5"), (512, 256, 512)), (("conv7", "conv8"), (512, 256, 512))):
        for n, cin, cout in zip(names, dims[:-1], dims[1:]):
            conv1d(n, cin, cout, True)
    conv1d("conv6", 512, 64, False)
    conv1d("conv9", 512, 64, False)
    conv1d("conv_weight", 128, 1, False)
    for names, dims in ((("conv1", "conv2", "conv3"), (2, 64, 128, 128)), (("e_conv1", "e_conv2", "e_conv3"), (3, 64, 128, 256)),
                        (("t_conv1", "t_conv2", "t_conv3"), (3, 64, 128, 128)), (("conv4", "conv5", "conv6"), (512, 256, 512, 256))):
        for n, cin, cout in zip(names, dims[:-1], dims[1:]):
            conv1d(f"borderConv.{n}", cin, cout, False)
    sd["last_emb.0.weight"] = torch.randn((256, 960), generator=g) * 0.05
    sd["last_emb.0.bias"] = torch.randn(256, generator=g) * 0.05
    sd["last_emb.2.weight"] = torch.randn((32, 256), generator=g) * 0.05
    sd["last_emb.2.bias"] = torch.randn(32, generator=g) * 0.05
    return {f"module.point_feat.{k}": v for k, v in sd.items()}


def save_published(state, path):
    torch.save({"epoch": 7, "model_state_dict": state, "optim_state_dict": {"lr": 1e-4}}, path)
    return path


def test_se_file_converts_strictly(tmp_path):
    src = save_published(published_se_state(), tmp_path / "best_seed_model.pthCar")
    assert kind_of(published_state(torch.load(src, weights_only=True))) == "spatial_embeddings"
    info = convert_pointtrack_file(src, tmp_path / "se.pt")
    assert info["kind"] == "spatial_embeddings" and abs(info["parameters"] / 1e6 - 2.25) < 0.01
    seg = load_segmenter(tmp_path / "se.pt")
    assert seg.kind == "spatial_embeddings" and seg.classes == ("car",)
    assert seg.config.pad_to == (384, 1248) and seg.config.threshold == 0.94 and seg.config.min_pixel == 160
    sd = published_se_state()
    net = seg.network.state_dict()
    for k in ("encoder.layers.6.conv.weight", "decoders.0.output_conv.weight", "decoders.1.layers.3.bn.running_var",
              "encoder.layers.14.conv1x3_2.bias"):
        assert torch.equal(net[k], sd["module." + k])
    with torch.no_grad():
        assert seg.network(torch.rand(1, 3, 32, 64)).shape == (1, 5, 32, 64)


def test_se_converter_is_strict(tmp_path):
    sd = published_se_state()
    del sd["module.encoder.layers.3.bn1.running_var"]
    with pytest.raises(ValueError, match="not filled"):
        convert_pointtrack_file(save_published(sd, tmp_path / "a.pth"), tmp_path / "o.pt")
    sd = published_se_state()
    sd["module.encoder.layers.15.conv3x1_1.weight"] = torch.zeros(128, 128, 3, 1)
    with pytest.raises(ValueError, match="no motskit counterpart"):
        convert_pointtrack_file(save_published(sd, tmp_path / "b.pth"), tmp_path / "o.pt")
    sd = published_se_state()
    sd["module.encoder.initial_block.conv.weight"] = torch.zeros(13, 3, 5, 5)
    with pytest.raises(ValueError, match="shape mismatch"):
        convert_pointtrack_file(save_published(sd, tmp_path / "c.pth"), tmp_path / "o.pt")
    sd = published_se_state()
    for k in [k for k in sd if "num_batches_tracked" in k]:
        del sd[k]  # older PyTorch files have no counters: fine
    convert_pointtrack_file(save_published(sd, tmp_path / "d.pth"), tmp_path / "o.pt")


def test_embedder_file_converts_and_runs_exact(tmp_path):
    src = save_published(published_embedder_state(), tmp_path / "PointTrack.pthCar")
    info = convert_pointtrack_file(src, tmp_path / "emb.pt")
    assert info["kind"] == "embedder"
    emb = load_embedder(tmp_path / "emb.pt", "cpu")  # 'auto' points keep 1000 + 500 for this layout
    assert emb.points.layout == "pointtrack" and (emb.points.n_fg, emb.points.n_env) == (1000, 500)
    assert emb.cfg.classes == ("car",) and emb.dim == 32
    sd = published_embedder_state()
    own = emb.model.state_dict()
    pairs = {"conv1.weight": "fg_offset.0.weight", "conv2_bn.running_mean": "fg_offset.4.running_mean",
             "e_conv3.bias": "fg_colour.6.bias", "conv4.weight": "head_avg.0.weight", "conv6.weight": "head_avg.6.weight",
             "conv8_bn.weight": "head_max.4.weight", "conv9.bias": "head_max.6.bias", "conv_weight.weight": "attention.weight",
             "borderConv.t_conv2.weight": "env_category.2.weight", "borderConv.conv6.bias": "env_fusion.4.bias",
             "borderConv.e_conv1.weight": "env_colour.0.weight", "last_emb.2.weight": "fusion.2.weight"}
    for a, b in pairs.items():
        assert torch.equal(own[f"nets.1.{b}"], sd[f"module.point_feat.{a}"]), a
    from motskit.data.containers import Detections

    img = np.random.default_rng(0).integers(0, 255, (40, 60, 3), dtype=np.uint8)
    m = np.zeros((2, 40, 60), bool)
    m[0, 5:20, 5:25] = True
    m[1, 22:35, 30:55] = True
    dets = Detections.from_bitmaps(m, np.array([1, 1]), np.array([0.9, 0.8]))
    pc, _ = emb.point_clouds(img, dets)
    assert pc.fg.shape == (2, 1000, 5) and pc.env.shape == (2, 500, 8)
    out = emb.embed_clouds((pc, torch.tensor([1, 1])))
    assert out.shape == (2, 32) and np.isfinite(out).all()
    emb.reset(0)
    a = emb.embed(img, dets)
    emb.reset(0)
    assert np.array_equal(a, emb.embed(img, dets))  # seeded sampling


def test_embedder_converter_is_strict(tmp_path):
    sd = published_embedder_state()
    sd["module.point_feat.conv10.weight"] = torch.zeros(1, 1, 1)
    with pytest.raises(ValueError, match="not in PointTrack's embedding layout"):
        convert_pointtrack_file(save_published(sd, tmp_path / "a.pth"), tmp_path / "o.pt")
    sd = published_embedder_state()
    del sd["module.point_feat.borderConv.t_conv1.bias"]
    with pytest.raises(ValueError, match="not filled"):
        convert_pointtrack_file(save_published(sd, tmp_path / "b.pth"), tmp_path / "o.pt")
    sd = published_embedder_state()
    sd["module.point_feat.last_emb.2.weight"] = torch.zeros(16, 256)
    with pytest.raises(ValueError, match="shape mismatch"):
        convert_pointtrack_file(save_published(sd, tmp_path / "c.pth"), tmp_path / "o.pt")
    torch.save({"model_state_dict": {"module.backbone.x": torch.zeros(1)}}, tmp_path / "d.pth")
    with pytest.raises(ValueError, match="neither"):
        convert_pointtrack_file(tmp_path / "d.pth", tmp_path / "o.pt")


def test_cli_convert_pointtrack(tmp_path, capsys):
    src = save_published(published_embedder_state(), tmp_path / "PointTrack.pthCar")
    assert main(["convert", "--from", "pointtrack", str(src), "--out", str(tmp_path / "e.pt")]) == 0
    assert "embedder" in capsys.readouterr().out
    (tmp_path / "bad.pth").write_bytes(b"not a checkpoint")
    assert main(["convert", "--from", "pointtrack", str(tmp_path / "bad.pth"), "--out", str(tmp_path / "x.pt")]) == 1
    assert "cannot read checkpoint" in capsys.readouterr().err


def test_converted_embedder_under_cpu_autocast(tmp_path):
    src = save_published(published_embedder_state(), tmp_path / "PointTrack.pthCar")
    convert_pointtrack_file(src, tmp_path / "emb.pt")
    emb = load_embedder(tmp_path / "emb.pt", "cpu")
    fg, env, box = torch.rand(2, 1000, 5), torch.rand(2, 500, 8), torch.rand(2, 64)
    cls = torch.tensor([1, 1])
    with torch.no_grad():
        ref = emb.model(fg, env, box, cls)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            out = emb.model(fg, env, box, cls)
    assert out.dtype == torch.float32 and torch.nn.functional.cosine_similarity(out, ref).min() > 0.95
