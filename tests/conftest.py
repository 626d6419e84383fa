"""Shared fixtures: paths of the shipped missions."""

import sys
from pathlib import Path

import pytest

# tests.support.* and the benchmark scripts' benchmarks.*; appended, so the installed
# stlmission wins
sys.path.append(str(Path(__file__).resolve().parents[1]))

from tests.support.paths import SPECS  # noqa: E402


@pytest.fixture
def specs() -> Path:
    return SPECS
