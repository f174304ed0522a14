"""Layers: models/ and tracking/ hold algorithms only; what serves the command line and
files lives in app/ (and cli/)."""

from __future__ import annotations

import ast
from pathlib import Path

import motskit

SRC = Path(motskit.__file__).resolve().parent


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


def test_models_import_neither_tracking_nor_app():
    bad = {str(p.relative_to(SRC)): sorted(m for m in _imports(p)
                                           if m.startswith(("motskit.tracking", "motskit.app", "motskit.cli")))
           for p in (SRC / "models").rglob("*.py")}
    assert {k: v for k, v in bad.items() if v} == {}


def test_tracking_and_eval_do_not_import_app_or_cli():
    bad = {str(p.relative_to(SRC)): sorted(m for m in _imports(p)
                                           if m.startswith(("motskit.app", "motskit.cli", "motskit.pipeline")))
           for d in ("tracking", "eval") for p in (SRC / d).rglob("*.py")}
    assert {k: v for k, v in bad.items() if v} == {}


def test_pipeline_uses_protocols_not_hasattr():
    text = (SRC / "pipeline.py").read_text()
    assert "hasattr(" not in text and "class Segmenter(Protocol)" in text and "class Embedder(Protocol)" in text
