"""The application layer: what serves the command line and files.

Frame sources (`sources`), checks made before any work (`checks`), checkpoint loading
(`checkpoints`), streaming outputs (`outputs`: KITTI MOTS txt, per-track trajectories,
MOT-style box CSV), tracking a source with the pipeline (`track`), tracking detection
files (`associate`) and the embedder's validation by tracking (`validation`).
`motskit.tracking` and `motskit.models` hold the algorithms only.
"""
