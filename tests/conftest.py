"""Shared, small, seeded fixtures. Paths to real files live here too."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# A copy of ../shared/real/sean_warehouse_map (BSD-3, Yale Interactive Machines Group),
# so the tests do not depend on what sits beside the checkout.
REAL_MAP_DIR = ROOT / "tests" / "data" / "sean_warehouse_map"


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def real_map_dir() -> Path:
    return REAL_MAP_DIR
