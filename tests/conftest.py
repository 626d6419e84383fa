"""Shared fixtures: paths of the shipped missions."""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# the benchmark wrappers import benchmarks.*; appended, so the installed stlmission wins
sys.path.append(str(ROOT))
SPECS = ROOT / "specs"


@pytest.fixture
def specs() -> Path:
    return SPECS
