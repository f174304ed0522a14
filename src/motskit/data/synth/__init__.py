"""Synthetic KITTI-MOTS-like data: street scenes with cars and pedestrians, written in the
exact KITTI MOTS layout with ground truth (see `generate` and `SynthConfig`)."""

from motskit.data.synth.config import SCENARIOS, SynthConfig
from motskit.data.synth.generate import SequenceRun, generate, sequence_names

__all__ = ["SCENARIOS", "SequenceRun", "SynthConfig", "generate", "sequence_names"]
