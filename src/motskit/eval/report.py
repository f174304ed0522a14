"""Evaluation results: per class, per sequence, and the mean of the classes; table and JSON.

Metric values are fractions (like TrackEval), counts are ints; the table prints ratios
as percentages. HOTA-family values are the mean over the 19 alpha thresholds.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# motskit name -> (metric module key, TrackEval field)
METRICS: dict[str, tuple[str, str]] = {
    "sMOTSA": ("CLEAR", "sMOTA"), "MOTSA": ("CLEAR", "MOTA"), "MOTSP": ("CLEAR", "MOTP"),
    "MODSA": ("CLEAR", "MODA"), "Recall": ("CLEAR", "CLR_Re"), "Precision": ("CLEAR", "CLR_Pr"),
    "TP": ("CLEAR", "CLR_TP"), "FP": ("CLEAR", "CLR_FP"), "FN": ("CLEAR", "CLR_FN"),
    "IDS": ("CLEAR", "IDSW"), "MT": ("CLEAR", "MT"), "PT": ("CLEAR", "PT"), "ML": ("CLEAR", "ML"),
    "Frag": ("CLEAR", "Frag"),
    "HOTA": ("HOTA", "HOTA"), "DetA": ("HOTA", "DetA"), "AssA": ("HOTA", "AssA"), "LocA": ("HOTA", "LocA"),
    "DetRe": ("HOTA", "DetRe"), "DetPr": ("HOTA", "DetPr"), "AssRe": ("HOTA", "AssRe"),
    "AssPr": ("HOTA", "AssPr"), "HOTA(0)": ("HOTA", "HOTA(0)"), "LocA(0)": ("HOTA", "LocA(0)"),
    "IDF1": ("Identity", "IDF1"), "IDR": ("Identity", "IDR"), "IDP": ("Identity", "IDP"),
    "IDTP": ("Identity", "IDTP"), "IDFN": ("Identity", "IDFN"), "IDFP": ("Identity", "IDFP"),
}
COUNT_METRICS = frozenset({"TP", "FP", "FN", "IDS", "MT", "PT", "ML", "Frag", "IDTP", "IDFN", "IDFP"})
TABLE_COLUMNS = ("sMOTSA", "MOTSA", "MOTSP", "Recall", "Precision", "TP", "FP", "FN", "IDS", "MT", "PT", "ML",
                 "Frag", "HOTA", "DetA", "AssA", "LocA", "IDF1")


def flatten(raw: dict) -> dict:
    """{'CLEAR': {...}, 'HOTA': {...}, 'Identity': {...}} -> {motskit name: float | int}."""
    out = {}
    for name, (metric, fld) in METRICS.items():
        v = raw[metric][fld]
        if isinstance(v, np.ndarray):
            v = float(np.mean(v))
        elif name in COUNT_METRICS:
            v = int(v)
        else:
            v = float(v)
        out[name] = v
    return out


@dataclass
class EvalReport:
    """combined[cls][metric]: over all sequences; mean[metric]: mean of the classes
    (TrackEval's class average: ratios averaged, counts summed); per_sequence[seq][cls][metric].
    raw holds TrackEval-shaped dicts (HOTA arrays over alpha) for the combined results."""

    classes: tuple[str, ...]
    combined: dict[str, dict[str, float | int]]
    mean: dict[str, float | int]
    per_sequence: dict[str, dict[str, dict[str, float | int]]]
    raw: dict = field(default_factory=dict, repr=False)

    def to_json(self) -> dict:
        return {
            "classes": list(self.classes),
            "combined": self.combined,
            "mean": self.mean,
            "per_sequence": self.per_sequence,
            "hota_alphas": [round(a, 2) for a in np.arange(0.05, 0.99, 0.05).tolist()],
            "hota_per_alpha": {
                c: {f: np.asarray(self.raw[c]["HOTA"][f]).tolist() for f in ("HOTA", "DetA", "AssA", "LocA")}
                for c in self.classes if c in self.raw
            },
            "units": "fractions (not percent); counts are integers; HOTA family = mean over 19 alphas",
        }

    def format_table(self, columns=TABLE_COLUMNS) -> str:
        """Per-class rows plus the mean row; ratios in percent."""
        rows = [(c, self.combined[c]) for c in self.classes] + [("mean", self.mean)]
        header = ["class"] + list(columns)
        body = []
        for name, vals in rows:
            cells = [name]
            for m in columns:
                v = vals[m]
                cells.append(str(int(v)) if m in COUNT_METRICS else f"{100 * v:.2f}")
            body.append(cells)
        widths = [max(len(r[i]) for r in [header] + body) for i in range(len(header))]
        lines = ["  ".join(h.rjust(w) if i else h.ljust(w) for i, (h, w) in enumerate(zip(header, widths)))]
        lines.append("  ".join("-" * w for w in widths))
        for r in body:
            lines.append("  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths))))
        return "\n".join(lines)
