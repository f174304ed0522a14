"""Moved to motskit.app.associate (tracking from files is application code); this
re-export stays only while tests/benchmarks outside motskit import the old path."""

from motskit.app.associate import associate_dir, track_sequence  # noqa: F401
from motskit.app.checkpoints import load_embedder  # noqa: F401
