"""Write a synthetic dataset in the KITTI MOTS layout.

    <out>/training/image_02/<seq>/<frame:06d>.png   BGR frames
    <out>/instances/<seq>/<frame:06d>.png           16-bit id maps (class*1000+n, 10000 ignore)
    <out>/instances_txt/<seq>.txt                   KITTI MOTS txt (frame id class h w rle)
    <out>/train.seqmap, val.seqmap, fulltrain.seqmap
    <out>/events.json                               scripted occlusions / crossings with GT ids
    <out>/run.json                                  run record (config, seed, versions, time)

Everything but run.json is byte-identical for the same config (seed included).
"""

from __future__ import annotations

import json
import os
import shutil
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np

from motskit.config import to_dict
from motskit.data.classes import CAR, PEDESTRIAN
from motskit.data.kitti_mots import format_lines, write_seqmap
from motskit.data.synth import textures as tx
from motskit.data.synth.config import SynthConfig
from motskit.data.synth.scene import Annotator, Planner, Renderer
from motskit.runinfo import write_run_record


def sequence_names(cfg: SynthConfig) -> list[str]:
    return [f"{i:04d}" for i in range(cfg.sequences)]


class SequenceRun:
    """Plans sequence `index` of `cfg` from its own generator (seed, index) and renders
    frames in order (the id assignment needs frames in order)."""

    def __init__(self, cfg: SynthConfig, index: int):
        self.cfg = cfg
        self.rng = np.random.default_rng([int(cfg.seed), int(index)])
        self.scenario = cfg.scenario_of(index)
        self.plan = Planner(cfg, self.rng, self.scenario).plan()
        if cfg.backgrounds:
            bg = tx.load_background(cfg.backgrounds, self.rng, cfg.width, cfg.height)
        elif self.plan.ego:
            bg = None  # the renderer warps the ground every frame
        else:
            bg = tx.street_background(self.rng, self.plan.cam, self.plan.road)
        self.renderer = Renderer(self.plan, bg)
        self.annot = Annotator(self.plan)
        self._next = 0

    def frame(self, t: int):
        if t != self._next:
            raise ValueError(f"frames must be rendered in order (expected {self._next}, got {t})")
        self._next += 1
        img, idm, heights = self.renderer.frame(t)
        final, det = self.annot(idm, heights)
        return img, final, det

    def events(self) -> list[dict]:
        out = []
        for e in self.plan.events:
            e = dict(e)
            if "actor" in e:
                k = e.pop("actor")
                e["id"] = self.annot.gt_ids.get(k)
                if e["type"] == "occlusion":
                    e["observed_gap"] = _gap_around(self.annot.seen.get(k, []), e["frame"])
            if "actors" in e:
                e["ids"] = [self.annot.gt_ids.get(a) for a in e.pop("actors")]
            out.append(e)
        return out


def _imwrite(path: Path, arr: np.ndarray, params) -> None:
    if not cv2.imwrite(str(path), arr, params):
        raise OSError(f"cannot write {path}")


def png_params(cfg: SynthConfig) -> list[int]:
    """zlib level and the RLE strategy: on noisy frames it is both faster and smaller than
    the default filter strategy (standard PNG either way)."""
    return [cv2.IMWRITE_PNG_COMPRESSION, int(cfg.png_compression), cv2.IMWRITE_PNG_STRATEGY,
            cv2.IMWRITE_PNG_STRATEGY_RLE]


def _gap_around(frames: list[int], t: float):
    """[first, last] absent frame of the gap in `frames` that contains t (annotated right
    before and after it), or None."""
    for a, b in zip(frames, frames[1:]):
        if b - a > 1 and a < t < b:
            return [a + 1, b - 1]
    return None


def _write_sequence(root: Path, cfg: SynthConfig, index: int, name: str, pbar=None) -> dict:
    run = SequenceRun(cfg, index)
    img_dir = root / "training" / "image_02" / name
    png_dir = root / "instances" / name
    img_dir.mkdir(parents=True, exist_ok=True)
    png_dir.mkdir(parents=True, exist_ok=True)
    params = png_params(cfg)
    lines: list[str] = []
    n_masks = {CAR: 0, PEDESTRIAN: 0, 10: 0}
    # PNG encoding releases the GIL: two writer threads overlap it with rendering
    pending: deque = deque()
    with ThreadPoolExecutor(max_workers=2) as pool:
        for t in range(cfg.frames):
            img, final, det = run.frame(t)
            pending.append(pool.submit(_imwrite, img_dir / f"{t:06d}.png", img, params))
            pending.append(pool.submit(_imwrite, png_dir / f"{t:06d}.png", final, params))
            while len(pending) > 8:
                pending.popleft().result()
            if len(det):
                lines.extend(format_lines(t, det))
                for c in det.classes:
                    n_masks[int(c)] += 1
            if pbar is not None:
                pbar.update(1)
        while pending:
            pending.popleft().result()
    txt = root / "instances_txt" / f"{name}.txt"
    txt.parent.mkdir(parents=True, exist_ok=True)
    txt.write_text("".join(s + "\n" for s in lines), encoding="ascii")
    ids = sorted(run.annot.gt_ids.values())
    return dict(
        scenario=run.scenario,
        frames=cfg.frames,
        tracks={"car": sum(i // 1000 == CAR for i in ids), "pedestrian": sum(i // 1000 == PEDESTRIAN for i in ids)},
        masks={"car": n_masks[CAR], "pedestrian": n_masks[PEDESTRIAN], "ignore_frames": n_masks[10]},
        events=run.events(),
    )


def _write_sequence_job(args):
    root, cfg, index, name = args
    return name, _write_sequence(root, cfg, index, name)


SYNTH_MARKER = ".motskit-synth"


def is_synth_output(folder: Path) -> bool:
    """The folder holds motskit synth output: the marker file, or (data written before the
    marker existed) a run.json of kind 'motskit synth'."""
    if (folder / SYNTH_MARKER).is_file():
        return True
    try:
        return json.loads((folder / "run.json").read_text()).get("kind") == "motskit synth"
    except (OSError, ValueError, AttributeError):
        return False


def generate(out_dir, config: SynthConfig, progress: bool = True, overwrite: bool = False,
             workers: int = 1) -> list[str]:
    """Generate `config.sequences` sequences into `out_dir` (KITTI MOTS layout, see the
    module docstring) and return the sequence names. The data is written to a temporary
    sibling folder and renamed into place when complete. An existing non-empty `out_dir`
    is an error unless `overwrite`. `workers` > 1 renders sequences in parallel processes
    (the output does not depend on it: each sequence has its own generator)."""
    cfg = config
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: exists and is not a folder (never replaced; choose another output)")
    if out.exists() and any(out.iterdir()):
        if not overwrite:
            raise ValueError(f"{out}: output folder exists and is not empty (use overwrite)")
        if not is_synth_output(out):
            raise ValueError(f"{out}: overwrite refused: the folder was not written by motskit synth (no "
                             f"{SYNTH_MARKER} marker); remove it yourself or choose another output")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.partial-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    names = sequence_names(cfg)
    pbar = None
    if progress:
        from tqdm import tqdm

        pbar = tqdm(total=cfg.sequences * cfg.frames, desc="synth", unit="frame")
    try:
        info = {}
        if workers > 1 and len(names) > 1:
            from concurrent.futures import ProcessPoolExecutor

            jobs = [(tmp, cfg, i, n) for i, n in enumerate(names)]
            with ProcessPoolExecutor(min(workers, len(names))) as ex:
                for name, rec in ex.map(_write_sequence_job, jobs):
                    info[name] = rec
                    if pbar is not None:
                        pbar.update(cfg.frames)
        else:
            for i, name in enumerate(names):
                info[name] = _write_sequence(tmp, cfg, i, name, pbar)
        val = set(cfg.val_sequences())
        lengths = {n: cfg.frames for n in names}
        write_seqmap(tmp / "train.seqmap", {n: cfg.frames for i, n in enumerate(names) if i not in val})
        write_seqmap(tmp / "val.seqmap", {n: cfg.frames for i, n in enumerate(names) if i in val})
        write_seqmap(tmp / "fulltrain.seqmap", lengths)
        events = {n: info[n].pop("events") for n in names}
        (tmp / "events.json").write_text(json.dumps(events, indent=1, sort_keys=True))
        write_run_record(tmp, config=to_dict(cfg), seed=cfg.seed,
                         extra={"kind": "motskit synth", "sequences": info,
                                "splits": {"train": [n for i, n in enumerate(names) if i not in val],
                                           "val": [names[i] for i in sorted(val)]}})
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        if pbar is not None:
            pbar.close()
    (tmp / SYNTH_MARKER).write_text("written by motskit synth; `motskit synth --overwrite` may replace this folder\n")
    if out.exists():
        shutil.rmtree(out)  # empty, or checked above to be motskit synth output
    os.replace(tmp, out)
    return names
