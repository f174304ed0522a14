"""CUDA tests: every device-dependent path of motskit run on the GPU and compared with its
CPU result. All are marked `cuda` and skipped without a CUDA device, so CI (CPU) only
collects them; `pytest -m cuda tests/test_cuda.py` runs them on a GPU machine
(benchmarks/gpu_suite.py does, on a lent one).

MOTSKIT_CUDA_TEST_DEVICE=cpu runs the same bodies with "cpu" for the GPU (CPU against CPU:
only a check that the tests themselves run, for machines without a GPU; the timer and
nccl tests need CUDA and stay skipped).

Comparisons turn TF32 off (cuDNN convolutions default to TF32 on Ampere+, a ~1e-3
relative error that is not a bug), so fp32 results must agree to fp32 rounding.
"""

from __future__ import annotations

import copy
import importlib.util
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
import torch

DEV = os.environ.get("MOTSKIT_CUDA_TEST_DEVICE", "cuda")
CUDA = torch.cuda.is_available()
pytestmark = [pytest.mark.cuda, pytest.mark.skipif(DEV == "cuda" and not CUDA, reason="no CUDA device")]
needs_cuda = pytest.mark.skipif(not CUDA, reason="needs a real CUDA device")
REPO = Path(__file__).resolve().parents[1]
HAS_SE = importlib.util.find_spec("motskit.models.spatial_embeddings") is not None


@pytest.fixture
def exact_fp32():
    """No TF32, deterministic cuDNN, for the duration of a test."""
    old = (torch.backends.cuda.matmul.allow_tf32, torch.backends.cudnn.allow_tf32,
           torch.backends.cudnn.deterministic, torch.backends.cudnn.benchmark)
    torch.backends.cuda.matmul.allow_tf32 = False
    torch.backends.cudnn.allow_tf32 = False
    torch.backends.cudnn.deterministic = True
    torch.backends.cudnn.benchmark = False
    yield
    (torch.backends.cuda.matmul.allow_tf32, torch.backends.cudnn.allow_tf32,
     torch.backends.cudnn.deterministic, torch.backends.cudnn.benchmark) = old


def random_frame(seed, n=12, H=60, W=90):
    """A frame of n random elliptic objects (overlapping, one touching the border), classes
    car / pedestrian / ignore."""
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    m = np.zeros((n, H, W), bool)
    for i in range(n):
        h, w = int(rng.integers(3, max(4, H // 2))), int(rng.integers(3, max(4, W // 3)))
        y, x = int(rng.integers(0, H - h)), int(rng.integers(0, W - w))
        yy, xx = np.ogrid[:h, :w]
        m[i, y:y + h, x:x + w] = ((yy - h / 2) ** 2 / (h / 2) ** 2 + (xx - w / 2) ** 2 / (w / 2) ** 2) < 1.2
        m[i, y, x] = True
    m[0, :, -3:] = True
    cls = rng.choice([1, 2, 10], n)
    return img, m, cls


def synth_frames(frames=2, width=960, height=288, density=1.5, seed=3):
    """Synthetic KITTI-like frames and their ground truth (ignore regions dropped)."""
    from motskit.data import kitti_mots as km
    from motskit.data.classes import IGNORE
    from motskit.data.synth import SynthConfig, generate

    with tempfile.TemporaryDirectory() as tmp:
        generate(tmp, SynthConfig(width=width, height=height, frames=frames, sequences=1, seed=seed,
                                  density=density), progress=False, overwrite=True)
        lay = km.KittiMOTSLayout(tmp)
        images = [lay.read_image("0000", t) for t in range(frames)]
        gt = lay.load_gt("0000")
    dets = [gt.frame(t).select(gt.frame(t).classes != IGNORE) for t in range(frames)]
    return images, dets


def mask_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    fa = a.reshape(len(a), -1).astype(np.float64)
    fb = b.reshape(len(b), -1).astype(np.float64)
    inter = fa @ fb.T
    return inter / np.maximum(fa.sum(1)[:, None] + fb.sum(1)[None] - inter, 1)


# ---- point clouds ------------------------------------------------------------------------


@pytest.mark.parametrize("seed,size,n", [(0, (60, 90), 12), (1, (375, 1242), 30)])
def test_point_clouds_cuda_equal_cpu(seed, size, n):
    """Points sampled on the GPU, injected into the CPU builder and into the numpy reference,
    give the same features; injected ranks give identical clouds on both devices."""
    from motskit.models.pointtrack.config import PointCloudConfig
    from motskit.models.pointtrack.pointcloud import build_point_clouds, sample_ranks
    from motskit.models.pointtrack.pointcloud_ref import point_clouds_ref

    img, m, cls = random_frame(seed, n, *size)
    cfg = PointCloudConfig(n_fg=64, n_env=32)
    gpu_args = (torch.from_numpy(img).to(DEV), torch.from_numpy(m).to(DEV), torch.from_numpy(cls).to(DEV), cfg)
    cpu_args = (torch.from_numpy(img), torch.from_numpy(m), torch.from_numpy(cls), cfg)
    pc = build_point_clouds(*gpu_args, torch.Generator(device=DEV).manual_seed(seed))
    assert pc.fg.device.type == torch.device(DEV).type and pc.fg_pix.device.type == torch.device(DEV).type
    cpu = build_point_clouds(*cpu_args, fg_pix=pc.fg_pix.cpu(), env_pix=pc.env_pix.cpu())
    for name in ("fg", "env", "box", "centres"):
        torch.testing.assert_close(getattr(pc, name).cpu(), getattr(cpu, name), atol=1e-6, rtol=0)
    for name in ("fg_count", "env_count", "boxes"):
        assert torch.equal(getattr(pc, name).cpu(), getattr(cpu, name)), name
    assert (pc.fg_count.cpu() == torch.from_numpy(m.reshape(n, -1).sum(1))).all()
    fg, env, box = point_clouds_ref(img, m, cls, cfg, fg_pix=pc.fg_pix.cpu().numpy(), env_pix=pc.env_pix.cpu().numpy())
    np.testing.assert_allclose(pc.fg.cpu().numpy(), fg, atol=1e-6, rtol=0)
    np.testing.assert_allclose(pc.env.cpu().numpy(), env, atol=1e-6, rtol=0)
    np.testing.assert_allclose(pc.box.cpu().numpy(), box, atol=1e-5, rtol=0)
    # the same ranks on both devices -> the same clouds
    g = torch.Generator().manual_seed(seed)
    fi, ei = sample_ranks(cpu.fg_count, 64, g), sample_ranks(cpu.env_count, 32, g)
    a = build_point_clouds(*gpu_args, fg_idx=fi.to(DEV), env_idx=ei.to(DEV))
    b = build_point_clouds(*cpu_args, fg_idx=fi, env_idx=ei)
    assert torch.equal(a.fg_pix.cpu(), b.fg_pix)
    torch.testing.assert_close(a.fg.cpu(), b.fg, atol=1e-6, rtol=0)
    torch.testing.assert_close(a.env.cpu(), b.env, atol=1e-6, rtol=0)


def test_point_clouds_cuda_rles_equal_bitmaps():
    """RLEs read on the GPU without decoding give the points the bitmaps give (same seed)."""
    from motskit.data import masks as mk
    from motskit.models.pointtrack.config import PointCloudConfig
    from motskit.models.pointtrack.pointcloud import RLEMasks, build_point_clouds

    img, m, cls = random_frame(5, 15, 120, 200)
    cfg = PointCloudConfig(n_fg=128, n_env=64)
    rles = mk.encode(m)
    boxes = torch.from_numpy(mk.rle_boxes(rles).astype(np.int64)).to(DEV)
    im, cl = torch.from_numpy(img).to(DEV), torch.from_numpy(cls).to(DEV)
    a = build_point_clouds(im, torch.from_numpy(m).to(DEV), cl, cfg, torch.Generator(device=DEV).manual_seed(1))
    b = build_point_clouds(im, RLEMasks(rles, m.shape[1:], DEV), cl, cfg,
                           torch.Generator(device=DEV).manual_seed(1), boxes=boxes)
    assert torch.equal(a.fg_pix, b.fg_pix) and torch.equal(a.env_pix, b.env_pix)
    torch.testing.assert_close(a.fg, b.fg, atol=0, rtol=0)
    torch.testing.assert_close(a.env, b.env, atol=0, rtol=0)


# ---- embedder -----------------------------------------------------------------------------


def test_embedder_cuda_matches_cpu(exact_fp32):
    """The bundled embedder on the GPU: the embeddings of GPU-built clouds equal the CPU
    network's on the same clouds; embed() is reproducible after reset(); RLE-only
    detections embed like their bitmaps."""
    from motskit.models.pointtrack import load_embedder
    from motskit.pipeline import bundled_weights

    images, dets = synth_frames(frames=1, width=1242, height=375, density=3.0)
    img, det = images[0], dets[0]
    assert len(det) >= 10
    path = bundled_weights("pointtrack")
    gpu = load_embedder(path, device=DEV)
    cpu = load_embedder(path, device="cpu", points=gpu.points)
    assert gpu.points == cpu.points
    bm = det.select(np.arange(len(det)))
    bm.get_bitmaps()
    clouds = gpu.point_clouds(img, bm)
    assert clouds[0].fg.device.type == torch.device(DEV).type
    e_gpu = gpu.embed_clouds(clouds)
    e_cpu = cpu.embed_clouds((clouds[0].to("cpu"), clouds[1].cpu()))
    assert e_gpu.shape == (len(det), gpu.dim) and np.isfinite(e_gpu).all()
    np.testing.assert_allclose(e_gpu, e_cpu, atol=2e-4, rtol=1e-4)
    gpu.reset(0)
    x = gpu.embed(img, bm)
    gpu.reset(0)
    np.testing.assert_array_equal(x, gpu.embed(img, bm))
    gpu.reset(0)
    rle_only = det.select(np.arange(len(det)))
    rle_only.bitmaps = None
    np.testing.assert_allclose(gpu.embed(img, rle_only), x, atol=1e-5, rtol=0)


def _half():
    """The autocast dtype of the pipeline's reduced precision on DEV (fp16 on CUDA; bf16 for
    the CPU self-check, where fp16 autocast is not the fast path)."""
    return torch.float16 if torch.device(DEV).type == "cuda" else torch.bfloat16


def test_embedder_autocast_close_to_fp32(exact_fp32):
    """The embedding network under autocast (what an fp16 pipeline runs) gives fp32
    embeddings close to the fp32 ones on the same clouds."""
    from motskit.models.pointtrack import load_embedder
    from motskit.pipeline import bundled_weights

    images, dets = synth_frames(frames=1, width=1242, height=375, density=3.0)
    emb = load_embedder(bundled_weights("pointtrack"), device=DEV)
    clouds = emb.point_clouds(images[0], dets[0])
    e32 = emb.embed_clouds(clouds)
    with torch.autocast(torch.device(DEV).type, dtype=_half()):
        e16 = emb.embed_clouds(clouds)
    assert e16.dtype == np.float32 and e16.shape == e32.shape
    cos = (e16 * e32).sum(1) / (np.linalg.norm(e16, axis=1) * np.linalg.norm(e32, axis=1))
    assert cos.min() > 0.99, cos.min()


# ---- SOLOv2 -------------------------------------------------------------------------------


def test_solov2_predict_cuda_matches_cpu(exact_fp32):
    """The bundled (trained) SOLOv2 on a synthetic frame: raw outputs agree with the CPU's,
    and so do the detections (same class, mask IoU >= 0.95, score within 0.01)."""
    from motskit.models.solov2 import load_segmenter
    from motskit.pipeline import bundled_weights

    images, _ = synth_frames(frames=1)
    path = bundled_weights("solov2")
    gpu, cpu = load_segmenter(path, device=DEV), load_segmenter(path, device="cpu")
    with torch.no_grad():
        xg, _ = gpu.preprocess(images)
        xc, _ = cpu.preprocess(images)
        torch.testing.assert_close(xg.cpu(), xc, atol=1e-5, rtol=0)
        og, oc = gpu(xg), cpu(xc)
    for a, b in zip(og.cate_preds + og.kernel_preds + [og.mask_feats], oc.cate_preds + oc.kernel_preds + [oc.mask_feats]):
        torch.testing.assert_close(a.cpu(), b, atol=2e-3, rtol=1e-3)
    dg = gpu.predict(images, min_score=0.3)[0]
    dc = cpu.predict(images, min_score=0.3)[0]
    assert len(dc) >= 3, "the bundled model should find objects on a synthetic frame"
    assert abs(len(dg) - len(dc)) <= max(1, len(dc) // 20)
    iou = mask_iou(dc.get_bitmaps(), dg.get_bitmaps())
    iou[dc.classes[:, None] != dg.classes[None, :]] = 0
    j = iou.argmax(1)
    good = (iou.max(1) >= 0.95) & (np.abs(dc.scores - dg.scores[j]) < 0.01)
    assert good.mean() >= 0.95, (good.mean(), len(dc), len(dg))


def test_solov2_predict_autocast_close_to_fp32():
    """SOLOv2 predict under autocast (fp16 on CUDA) finds the fp32 detections: same class,
    mask IoU >= 0.9, for at least 90% of those scoring >= 0.3."""
    from motskit.models.solov2 import load_segmenter
    from motskit.pipeline import bundled_weights

    images, _ = synth_frames(frames=1)
    seg = load_segmenter(bundled_weights("solov2"), device=DEV)
    d32 = seg.predict(images, min_score=0.3)[0]
    with torch.autocast(torch.device(DEV).type, dtype=_half()):
        d16 = seg.predict(images, min_score=0.3)[0]
    assert len(d32) >= 3 and d16.scores.dtype.kind == "f"
    if len(d16) == 0:
        pytest.fail(f"no detections under autocast ({len(d32)} in fp32)")
    iou = mask_iou(d32.get_bitmaps(), d16.get_bitmaps())
    iou[d32.classes[:, None] != d16.classes[None, :]] = 0
    assert (iou.max(1) >= 0.9).mean() >= 0.9, (iou.max(1), len(d32), len(d16))


def test_matrix_nms_cuda_equal_cpu(exact_fp32):
    from motskit.models.solov2.matrix_nms import mask_matrix_nms, matrix_nms_decay

    g = torch.Generator().manual_seed(0)
    n, h, w = 300, 48, 64
    centres = torch.randint(0, 48, (n, 2), generator=g)
    yy, xx = torch.meshgrid(torch.arange(h), torch.arange(w), indexing="ij")
    r = torch.randint(4, 16, (n,), generator=g)
    masks = ((yy[None] - centres[:, 0, None, None]) ** 2 + (xx[None] - centres[:, 1, None, None]) ** 2) < r[:, None, None] ** 2
    labels = torch.randint(0, 2, (n,), generator=g)
    scores = torch.rand(n, generator=g)
    for kernel in ("gaussian", "linear"):
        order = torch.argsort(scores, descending=True)
        a = matrix_nms_decay(masks[order].to(DEV), labels[order].to(DEV), kernel=kernel)
        b = matrix_nms_decay(masks[order], labels[order], kernel=kernel)
        assert a.device.type == torch.device(DEV).type
        torch.testing.assert_close(a.cpu(), b, atol=1e-5, rtol=1e-5)
        sa, la, ka = mask_matrix_nms(masks.to(DEV), labels.to(DEV), scores.to(DEV), kernel=kernel, nms_pre=200, max_num=50)
        sb, lb, kb = mask_matrix_nms(masks, labels, scores, kernel=kernel, nms_pre=200, max_num=50)
        assert torch.equal(ka.cpu(), kb) and torch.equal(la.cpu(), lb)
        torch.testing.assert_close(sa.cpu(), sb, atol=1e-5, rtol=1e-5)
        assert 0 < len(kb) <= 50


# ---- timing -------------------------------------------------------------------------------


@needs_cuda
def test_stage_timer_synchronises_cuda():
    """StageTimer('cuda') charges the GPU work to its stage (it waits for the kernels);
    without synchronisation only the launches would be timed."""
    from motskit.pipeline import StageTimer

    x = torch.randn(4096, 4096, device="cuda")

    def work():
        for _ in range(30):
            x @ x

    work()
    start, end = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
    torch.cuda.synchronize()
    start.record()
    work()
    end.record()
    torch.cuda.synchronize()
    gpu_ms = start.elapsed_time(end)
    assert gpu_ms > 5, "the work is too short to tell launches from execution"
    synced = StageTimer(torch.device("cuda"))
    t0 = synced.start()
    work()
    synced.stop("work", t0)
    unsynced = StageTimer("cpu")
    torch.cuda.synchronize()
    t0 = unsynced.start()
    work()
    unsynced.stop("work", t0)
    torch.cuda.synchronize()
    assert synced.summary()["work"]["mean_ms"] >= 0.9 * gpu_ms
    assert unsynced.summary()["work"]["mean_ms"] < 0.5 * gpu_ms


# ---- training -----------------------------------------------------------------------------


def test_train_cuda_amp_runs_and_loads_on_cpu(tmp_path):
    """A few SOLOv2 training steps on the GPU with AMP (fp16 autocast + grad scaling):
    finite losses, a used grad scaler, a checkpoint the CPU loads."""
    from motskit.data.synth import SynthConfig, generate
    from motskit.models.solov2 import load_segmenter
    from motskit.models.solov2.train import TrainSegConfig, train
    from motskit.models.solov2.transforms import AugmentConfig

    generate(tmp_path / "d", SynthConfig(width=256, height=96, frames=4, sequences=1, seed=1, density=1.5),
             progress=False)
    cfg = TrainSegConfig(model_preset="tiny", augment=AugmentConfig(short_sizes=(96,), max_long=256),
                         train_split=None, batch_size=2, epochs=3, max_iters=5, warmup_iters=1, log_every=1,
                         lr=0.002, optimizer="adamw", amp=True)
    res = train(cfg, tmp_path / "d", tmp_path / "o", device=DEV, progress=False)
    assert res["iterations"] == 5 and np.isfinite(res["last"]["loss"])
    assert next(res["model"].parameters()).device.type == torch.device(DEV).type
    st = torch.load(tmp_path / "o" / "checkpoint_last.pt", weights_only=False, map_location="cpu")
    if DEV == "cuda":
        assert st["scaler"] and st["scaler"]["scale"] > 0  # the scaler was enabled
    m = load_segmenter(res["checkpoint"], device="cpu")
    assert next(m.parameters()).device.type == "cpu"


DDP_SCRIPT = r'''
import copy, sys, torch, torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel as DDP
from motskit.models.solov2 import SOLOv2, preset
from motskit.models.solov2.loss import SOLOv2Loss
from motskit.models.solov2.targets import build_targets
DEVICE = sys.argv[1]  # "cuda" (nccl); "cpu" (gloo) only to check the script itself
torch.backends.cudnn.deterministic = True
torch.backends.cudnn.allow_tf32 = False
torch.backends.cuda.matmul.allow_tf32 = False
BACKEND = "nccl" if DEVICE == "cuda" else "gloo"
dist.init_process_group(BACKEND)
assert dist.get_backend() == BACKEND, dist.get_backend()
if DEVICE == "cuda":
    torch.cuda.set_device(0)
t = torch.full((4,), 3.0, device=DEVICE)
dist.all_reduce(t)
assert t.tolist() == [3.0 * dist.get_world_size()] * 4
torch.manual_seed(0)
net = SOLOv2(preset("tiny")).to(DEVICE)
ref = copy.deepcopy(net)
ddp = DDP(net, device_ids=[0] if DEVICE == "cuda" else None)
cfg = net.config
x = torch.randn(2, 3, 64, 96, device=DEVICE)
masks = torch.zeros(3, 64, 96, dtype=torch.bool, device=DEVICE)
masks[0, 10:30, 10:50] = True; masks[1, 20:60, 60:80] = True; masks[2, 5:20, 70:90] = True
tg = [build_targets(masks, torch.tensor([0, 1, 0]), cfg.grids, cfg.scale_ranges, cfg.num_classes, cfg.sigma)] * 2
crit = SOLOv2Loss()
for model in (ddp, ref):
    o = model(x)
    crit(o.cate_preds, o.kernel_preds, o.mask_feats, tg)["loss"].backward()
worst = max((a.grad - b.grad).abs().max().item() / (b.grad.abs().max().item() + 1e-12)
            for a, b in zip(net.parameters(), ref.parameters()) if b.grad is not None)
n = sum(1 for p in net.parameters() if p.grad is not None and p.grad.abs().sum() > 0)
print(f"DDP-OK {BACKEND} worst relative grad diff {worst:.2e}, {n} parameters with gradients")
assert worst < 1e-4 and n > 10
dist.barrier()
dist.destroy_process_group()
'''


@needs_cuda
def test_ddp_nccl_one_gpu(tmp_path):
    """torchrun, one process, the nccl backend: all-reduce works and a DDP-wrapped SOLOv2
    step gives the plain model's gradients. (motskit's train() uses DDP only for world
    size > 1, and NCCL refuses two ranks on one GPU, so a single GPU cannot run it.)"""
    script = tmp_path / "ddp.py"
    script.write_text(DDP_SCRIPT)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO / "src"), *filter(None, [os.environ.get("PYTHONPATH")])])}
    proc = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=1",
                           str(script), "cuda"], capture_output=True, text=True, timeout=180, env=env)
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-3000:])
    assert "DDP-OK nccl" in proc.stdout


# ---- the pipeline -------------------------------------------------------------------------


def test_pipeline_cuda_matches_cpu_segmentation():
    """MOTSPipeline on the GPU: every stage timed, tracks with ids, and as many tracks per
    frame as on the CPU (the samplers differ, so embeddings are not compared here)."""
    from motskit.pipeline import MOTSPipeline, PipelineConfig

    images, _ = synth_frames(frames=3)
    runs = []
    for dev in (DEV, "cpu"):
        pipe = MOTSPipeline.from_config(PipelineConfig(device=dev))
        pipe.reset()
        runs.append([pipe.step(im) for im in images])
        if dev == DEV:
            assert set(pipe.timer.summary()) == {"segmentation", "point_clouds", "embedding", "association"}
    for a, b in zip(*runs):
        assert len(a) > 0 and (a.ids >= 0).all()
        assert abs(len(a) - len(b)) <= 1


# ---- Spatial Embeddings (when motskit.models.spatial_embeddings exists) --------------------


@pytest.mark.skipif(not HAS_SE, reason="motskit.models.spatial_embeddings not present")
def test_se_clustering_cuda_equal_cpu():
    """The batched clustering on the GPU finds the CPU's instances (and the reference's)."""
    from motskit.models.spatial_embeddings.cluster import cluster
    from motskit.models.spatial_embeddings.cluster_ref import cluster_reference
    from motskit.models.spatial_embeddings.synthetic import synthetic_prediction

    for seed in (0, 1):
        pred = synthetic_prediction(375, 1242, n_objects=25, seed=seed)
        mc, sc = cluster(pred)
        mg, sg = cluster(pred.to(DEV))
        assert mg.device.type == torch.device(DEV).type
        assert len(sc) >= 5
        assert torch.equal(mg.cpu(), mc)
        torch.testing.assert_close(sg.cpu(), sc, atol=1e-6, rtol=0)
        mr, sr = cluster_reference(pred.to(DEV))
        assert torch.equal(mr.cpu(), mc)
        torch.testing.assert_close(sr.cpu(), sc, atol=1e-6, rtol=0)


@pytest.mark.skipif(not HAS_SE, reason="motskit.models.spatial_embeddings not present")
def test_se_predict_cuda_matches_cpu(exact_fp32):
    """The SE network's raw map on the GPU equals the CPU's; predict() on the GPU gives
    the instances that clustering the CPU's map gives."""
    from motskit.models.spatial_embeddings.config import SEConfig
    from motskit.models.spatial_embeddings.segmenter import SESegmenter, build_network, instances_to_detections

    images, _ = synth_frames(frames=1, width=1242, height=375)
    cfg = SEConfig()
    torch.manual_seed(0)
    net = build_network(cfg)
    gpu, cpu = SESegmenter(copy.deepcopy(net), cfg, DEV), SESegmenter(net, cfg, "cpu")
    rg, rc = gpu.raw(images)[0], cpu.raw(images)[0]
    assert rg.device.type == torch.device(DEV).type and rg.shape == rc.shape == (cfg.channels, 375, 1242)
    torch.testing.assert_close(rg.cpu(), rc, atol=2e-4, rtol=1e-3)
    d = gpu.predict(images)[0]
    ref = instances_to_detections(gpu.cluster(rc.to(DEV)), gpu.classes)
    assert len(d) == len(ref)
    if len(d):
        assert (mask_iou(d.get_bitmaps(), ref.get_bitmaps()).max(1) > 0.99).all()
