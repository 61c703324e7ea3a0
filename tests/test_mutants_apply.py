"""Every mutant of ``make mutants`` still applies: its text occurs exactly once in its file.

A rename in ``src/repro`` would otherwise turn a mutant into "NOT APPLICABLE" silently, and the
mutation check would stop guarding what it names.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from mutants import MUTANTS  # noqa: E402


@pytest.mark.parametrize("mutant", MUTANTS, ids=[m.name for m in MUTANTS])
def test_mutant_text_occurs_once(mutant):
    text = (ROOT / "src" / "repro" / mutant.file).read_text()
    assert text.count(mutant.old) == 1, f"{mutant.name}: {mutant.old!r} occurs {text.count(mutant.old)} times"
