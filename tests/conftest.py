"""Shared test fixtures.

Real data (licensed non-commercial, never copied into the repo) is read from
../shared/data/real beside the repository; tests that need it skip when it is absent.
"""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
REAL_DATA = REPO.parent / "shared" / "data" / "real"


@pytest.fixture
def real_data() -> Path:
    if not REAL_DATA.is_dir():
        pytest.skip(f"real data not present at {REAL_DATA}")
    return REAL_DATA


_TORCH_THREADS: list[int] = []


@pytest.fixture(autouse=True)
def _restore_torch_threads():
    """Some tests (and modules) set torch's thread count; give every test the same start."""
    import sys

    torch = sys.modules.get("torch")
    if torch is not None:
        if not _TORCH_THREADS:
            import os

            _TORCH_THREADS.append(int(os.environ.get("OMP_NUM_THREADS", 0)) or os.cpu_count() or 1)
        torch.set_num_threads(_TORCH_THREADS[0])
    yield
