"""keep_freed_memory: the mallopt call takes effect on glibc Linux and is idempotent."""

from __future__ import annotations

import platform

import numpy as np
import pytest

from socialrow.allocator import keep_freed_memory

glibc = platform.system() == "Linux" and platform.libc_ver()[0] == "glibc"


@pytest.mark.skipif(not glibc, reason="mallopt is glibc's")
def test_keep_freed_memory_applies_and_repeats() -> None:
    assert keep_freed_memory() is True
    assert keep_freed_memory() is True
    a = np.arange(5_000_000, dtype=np.float64)  # 40 MB blocks, above glibc's default limit
    assert float((a * 2.0 + 1.0)[-1]) == 2.0 * 4_999_999 + 1.0


@pytest.mark.skipif(glibc, reason="off glibc the call must decline, not fail")
def test_keep_freed_memory_declines_elsewhere() -> None:
    assert keep_freed_memory() is False
