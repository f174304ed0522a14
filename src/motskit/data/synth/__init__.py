"""Synthetic KITTI-MOTS-like data: street scenes with cars and pedestrians, written in the
exact KITTI MOTS layout with ground truth.

    from motskit.data.synth import SynthConfig, generate
    generate("data/synth", SynthConfig(sequences=8, frames=100, seed=0))
    # or: motskit synth --out data/synth --sequences 8 --frames 100 --seed 0

What is in it (see scene.py): a street seen from a stopped car at KITTI's camera height,
with perspective from the ground plane (lower = nearer = larger, horizon line); cars (five
body types; side, rear/front and oblique views; wheels, cabin, glass, lights) and
pedestrians (head, hair, torso, arms and legs with a walking cycle, coats, backpacks,
groups); per-object colour palettes and patterns constant over time under mild lighting
change and sensor noise; road with lane marks, zebra crossing, kerbs, sidewalks, verges,
facades and sky (or real frames via `backgrounds`); oncoming, leading, parked and cross
traffic, pedestrians crossing and walking along; static occluders (parked truck, pillar,
wall, tree, pole) with objects scripted to pass fully behind them and come back; scripted
crossings; tiny/far/mostly hidden objects as the ignore region (class 10, id 10000).
With `ego_prob` > 0 some sequences are driven instead: the camera moves forward, the road
is a ground texture warped per frame, parked cars, people and roadside occluders flow
towards the camera (off by default; static-camera output is unchanged by it).
Masks are disjoint by construction (painted far to near, the id map is the z-buffer); GT
ids are class*1000+n, n counted per class in order of first appearance, never reused.

Scenario "crossing" (SynthConfig.scenario; "mixed" = train default, val crossing) adds
look-alike pairs for appearance embeddings: same class, same shape, same depth within
~1 m and same speed within 5%, clearly different colour/pattern, crossing ("pass") or
meeting and turning back ("bounce"); geometry alone cannot tell the two outcomes apart.

events.json lists per sequence the scripted events with their GT ids (null when never
annotated):
    {"type": "occlusion", "id": 2004, "occluder": "truck", "frame": 17.1, "hidden_frames": [11, 23],
     "observed_gap": [10, 24]}
    {"type": "crossing", "kind": "pass"|"bounce", "lookalike": true, "ids": [2001, 2002], "frame": 20.6}
`frame` is the (fractional) frame of full overlap / of the occluder centre; hidden_frames
the planned fully hidden span; observed_gap the frames the id is really absent around
`frame` in the GT (null when it is not absent then, e.g. seen between other objects).
"""

from motskit.data.synth.config import SCENARIOS, SynthConfig
from motskit.data.synth.generate import SequenceRun, generate, sequence_names

__all__ = ["SCENARIOS", "SequenceRun", "SynthConfig", "generate", "sequence_names"]
