"""Class ids and category maps onto motskit's two MOTS classes (car, pedestrian).

KITTI MOTS ids are the canonical ones inside motskit: 1 car, 2 pedestrian, 10 ignore.
"""

from __future__ import annotations

CAR = 1
PEDESTRIAN = 2
IGNORE = 10

KITTI_MOTS_CLASSES: dict[int, str] = {CAR: "car", PEDESTRIAN: "pedestrian", IGNORE: "ignore"}
CLASS_NAMES: dict[int, str] = {CAR: "car", PEDESTRIAN: "pedestrian"}
CLASS_IDS: dict[str, int] = {v: k for k, v in CLASS_NAMES.items()}
VALID_CLASS_IDS = frozenset(KITTI_MOTS_CLASSES)

# KINS category ids (1 cyclist, 2 pedestrian, 4 car, 5 tram, 6 truck, 7 van, 8 misc);
# merged as the seed paper does: car, van, truck -> car; pedestrian, cyclist -> pedestrian.
KINS_TO_MOTS: dict[int, int] = {4: CAR, 6: CAR, 7: CAR, 1: PEDESTRIAN, 2: PEDESTRIAN}

# COCO 0-based contiguous label (what SOLOv2 heads output) -> MOTS class.
# person -> pedestrian; car, bus, truck -> car.
COCO80_TO_MOTS: dict[int, int] = {0: PEDESTRIAN, 2: CAR, 5: CAR, 7: CAR}
# COCO json category_id -> MOTS class (same classes, json ids).
COCO_CATEGORY_ID_TO_MOTS: dict[int, int] = {1: PEDESTRIAN, 3: CAR, 6: CAR, 8: CAR}


def class_id(name_or_id: str | int) -> int:
    """Resolve 'car' / 'pedestrian' / 1 / 2 to a KITTI MOTS class id."""
    if isinstance(name_or_id, int):
        if name_or_id not in CLASS_NAMES:
            raise ValueError(f"unknown class id {name_or_id}; known: {sorted(CLASS_NAMES)}")
        return name_or_id
    key = str(name_or_id).strip().lower()
    if key.isdigit():
        return class_id(int(key))
    if key not in CLASS_IDS:
        raise ValueError(f"unknown class {name_or_id!r}; known: {sorted(CLASS_IDS)}")
    return CLASS_IDS[key]


def map_labels(labels, mapping: dict[int, int]):
    """Map source labels through `mapping`; unmapped labels become 0 (drop)."""
    import numpy as np

    labels = np.asarray(labels)
    out = np.zeros(labels.shape, dtype=np.int64)
    for src, dst in mapping.items():
        out[labels == src] = dst
    return out
