"""The test tree itself: module basenames are unique (the folders are not packages, so two
``test_x.py`` in different folders make pytest refuse to import the second)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path


def test_test_module_basenames_are_unique() -> None:
    names = Counter(p.name for p in Path(__file__).parent.rglob("test_*.py"))
    assert not [name for name, count in names.items() if count > 1]
