"""Model zoo: published checkpoints motskit can run, downloaded into the user cache and
converted to motskit checkpoints.

    motskit weights list                 # name, kind, format, classes, licence, source
    motskit weights get solov2-light-r34-coco        # download (progress bar), verify, convert, print the path
    motskit weights get pointtrack-se-car --file best_seed_model.pthCar   # hosts with a manual step

`resolve_weights(name_or_path, role)` is what `--segmenter` / `--embedder` use: an existing
path passes through, "bundled" too, a zoo name becomes the converted checkpoint in the
cache (downloaded and converted first when the entry has a direct URL).

Cache: $XDG_CACHE_HOME/motskit/weights (default ~/.cache/motskit/weights), one folder per
entry holding the published file and `<name>.pt`, the motskit checkpoint. mmdetection
checkpoint names end in the first 8 hex digits of the file's SHA-256 (its publish_model
tool), which is checked; sizes are not known in advance and not checked.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import urllib.error
import urllib.request
from dataclasses import dataclass
from pathlib import Path

MMDET = "https://download.openmmlab.com/mmdetection/v2.0/solov2"
POINTTRACK_DRIVE = "https://drive.google.com/open?id=14Hn4ZztfjGUYEjVd-9FRNB5a-CtBkPXc"
POINTTRACK_BAIDU = "https://pan.baidu.com/s/1Mk9JWNcM1W08EAjhyq0yLA"


@dataclass(frozen=True)
class ZooEntry:
    name: str
    role: str  # "segmenter" or "embedder"
    format: str  # converter: "mmdet" or "pointtrack"
    classes: str
    licence: str
    url: str | None  # direct download; None: a manual step (see `manual`)
    filename: str
    source: str  # where the file is published (page / folder)
    sha256_prefix: str | None = None
    manual: str | None = None  # what the user has to do when there is no direct URL
    note: str = ""


def _mmdet(name, cfg, stamp, sha, note):
    return ZooEntry(name, "segmenter", "mmdet", "COCO 80 (person -> pedestrian; car, bus, truck -> car)",
                    "Apache-2.0 (mmdetection model zoo; trained on COCO)",
                    f"{MMDET}/{cfg}/{cfg}_{stamp}-{sha}.pth", f"{cfg}_{stamp}-{sha}.pth",
                    "https://github.com/open-mmlab/mmdetection/tree/v2.28.2/configs/solov2", sha, None, note)


_PT_MANUAL = ("PointTrack publishes this file in a Google Drive folder, which has no direct link per file "
              "(the download needs a confirmation page in a browser):\n"
              f"  1. open {POINTTRACK_DRIVE} (or Baidu Disk {POINTTRACK_BAIDU})\n"
              "  2. download {filename}\n"
              "  3. run: motskit weights get {name} --file /path/to/{filename}")

ZOO: tuple[ZooEntry, ...] = (
    _mmdet("solov2-r50-coco", "solov2_r50_fpn_3x_coco", "20220512_125856", "fed092d4",
           "SOLOv2 R-50 FPN, multi-scale 3x, COCO mask AP 37.5"),
    _mmdet("solov2-light-r18-coco", "solov2_light_r18_fpn_3x_coco", "20220511_083717", "75fa355b",
           "light SOLOv2 R-18, COCO mask AP 29.7"),
    _mmdet("solov2-light-r34-coco", "solov2_light_r34_fpn_3x_coco", "20220511_091839", "e51659d3",
           "light SOLOv2 R-34 (the seed paper's segmenter), COCO mask AP 31.9"),
    ZooEntry("pointtrack-se-car", "segmenter", "pointtrack", "car (KITTI MOTS)",
             "CC BY-NC 4.0 (PointTrack; non-commercial)", None, "best_seed_model.pthCar",
             "https://github.com/detectRecog/PointTrack (README: fine-tuned models on KITTI MOTS)", None,
             _PT_MANUAL, "Spatial Embeddings car segmenter of PointTrack (85.51 sMOTSA with the embedder, val)"),
    ZooEntry("pointtrack-embedder-car", "embedder", "pointtrack", "car (KITTI MOTS)",
             "CC BY-NC 4.0 (PointTrack; non-commercial)", None, "PointTrack.pthCar",
             "https://github.com/detectRecog/PointTrack (README: fine-tuned models on KITTI MOTS)", None,
             _PT_MANUAL, "PointTrack car embedding network (runs with PointTrack's exact 1000 + 500 point clouds)"),
)


class ZooError(ValueError):
    """A zoo problem the user can act on (unknown name, offline, bad file); no traceback."""


def cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "motskit" / "weights"


def entries() -> tuple[ZooEntry, ...]:
    return ZOO


def entry(name: str, zoo=None) -> ZooEntry:
    for e in zoo or ZOO:
        if e.name == name:
            return e
    raise ZooError(f"unknown zoo model {name!r}; known: {[e.name for e in zoo or ZOO]} (`motskit weights list`)")


def converted_path(e: ZooEntry) -> Path:
    return cache_dir() / e.name / f"{e.name}.pt"


def manual_steps(e: ZooEntry) -> str:
    return (e.manual or "").format(filename=e.filename, name=e.name)


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def download(url: str, dest: Path, progress: bool = True, timeout: float = 30.0) -> Path:
    """url -> dest (via dest.partial, renamed when complete), with a tqdm progress bar."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    part = dest.with_name(dest.name + ".partial")
    try:
        with urllib.request.urlopen(url, timeout=timeout) as r:  # noqa: S310 - http(s) URLs of the zoo table
            total = int(r.headers.get("Content-Length") or 0) or None
            from tqdm import tqdm

            with open(part, "wb") as f, tqdm(total=total, unit="B", unit_scale=True, desc=dest.name,
                                             disable=not progress) as bar:
                while True:
                    block = r.read(1 << 16)
                    if not block:
                        break
                    f.write(block)
                    bar.update(len(block))
        if total is not None and part.stat().st_size != total:
            raise ZooError(f"{url}: download incomplete ({part.stat().st_size} of {total} bytes); run it again")
    except (urllib.error.URLError, OSError, TimeoutError) as e:
        part.unlink(missing_ok=True)
        reason = getattr(e, "reason", None) or e
        raise ZooError(f"cannot download {url} ({reason}). Are you offline? Download the file by other means "
                       f"and pass it with --file PATH") from None
    os.replace(part, dest)
    return dest


def verify(e: ZooEntry, path: Path) -> None:
    if e.sha256_prefix:
        digest = sha256(path)
        if not digest.startswith(e.sha256_prefix):
            raise ZooError(f"{path}: SHA-256 {digest[:16]}... does not start with {e.sha256_prefix} (the published "
                           f"{e.filename}); the file is damaged or another one")


def convert(e: ZooEntry, src: Path, out: Path) -> Path:
    if e.format == "mmdet":
        from motskit.models.solov2.convert import convert_file

        convert_file(src, "mmdet", out, trust=False)
    elif e.format == "pointtrack":
        from motskit.models.pointtrack.convert import convert_pointtrack_file

        info = convert_pointtrack_file(src, out)
        want = "spatial_embeddings" if e.role == "segmenter" else "embedder"
        if info["kind"] != want:
            out.unlink(missing_ok=True)
            raise ZooError(f"{src}: is a PointTrack {info['kind']} file, but {e.name} is the {e.role} "
                           f"({e.filename})")
    else:
        raise ZooError(f"{e.name}: unknown format {e.format!r}")
    return out


def get(name: str, file=None, progress: bool = True, force: bool = False, zoo=None) -> Path:
    """Download (or take `file`), verify, convert; returns the motskit checkpoint's path."""
    e = entry(name, zoo)
    out = converted_path(e)
    if out.is_file() and not force and file is None:
        return out
    folder = out.parent
    folder.mkdir(parents=True, exist_ok=True)
    raw = folder / e.filename
    if file is not None:
        src = Path(file).expanduser()
        if not src.is_file():
            raise ZooError(f"{src}: no such file")
        verify(e, src)
        if src.resolve() != raw.resolve():
            shutil.copyfile(src, raw)
    elif raw.is_file() and not force:
        verify(e, raw)
    elif e.url is None:
        raise ZooError(f"{e.name} cannot be downloaded automatically.\n{manual_steps(e)}")
    else:
        download(e.url, raw, progress)
        try:
            verify(e, raw)
        except ZooError:
            raw.unlink(missing_ok=True)
            raise
    tmp = out.with_name(out.name + ".tmp")
    try:
        convert(e, raw, tmp)
    except (ValueError, FileNotFoundError) as err:
        tmp.unlink(missing_ok=True)
        raise ZooError(f"{raw}: cannot convert it as {e.name} ({err})") from None
    os.replace(tmp, out)
    return out


def resolve_weights(name_or_path, role: str | None = None, progress: bool = True, zoo=None):
    """What `--segmenter` / `--embedder` take: an existing path (returned as a Path), "bundled"
    (returned as is), None (as is), or a zoo name (its converted checkpoint, fetched and
    converted first if needed). role: "segmenter" / "embedder" to refuse the wrong kind."""
    if name_or_path is None or name_or_path == "bundled":
        return name_or_path
    p = Path(str(name_or_path)).expanduser()
    if p.exists():
        return p
    names = {e.name for e in zoo or ZOO}
    if str(name_or_path) not in names:
        raise FileNotFoundError(f"{name_or_path}: no such checkpoint file, and not a zoo model "
                                f"(`motskit weights list`: {sorted(names)})")
    e = entry(str(name_or_path), zoo)
    if role is not None and e.role != role:
        raise ZooError(f"{e.name} is a {e.role}, not a {role}")
    return get(e.name, progress=progress, zoo=zoo)


__all__ = ["ZOO", "ZooEntry", "ZooError", "cache_dir", "converted_path", "download", "entries", "entry", "get",
           "resolve_weights", "sha256"]
