"""Paths of the checkout that the tests read: the shipped specs and the golden fixtures."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SPECS = ROOT / "specs"
VEHICLES = SPECS / "vehicles"
FIXTURES = ROOT / "tests" / "fixtures"
