"""Snapshot validation and the id index."""

from __future__ import annotations

import numpy as np
import pytest

from socialrow.metrics import Snapshot
from socialrow.metrics.snapshot import IdIndex


def make(**over: object) -> Snapshot:
    kw: dict[str, object] = {
        "t_s": 0.0,
        "ids": [4, 2],
        "x": [0.0, 10.0],
        "y": [0.0, 0.0],
        "heading": [0.0, 0.0],
        "speed": [10.0, 10.0],
        "length": 5.0,
        "width": 2.0,
        "lane": [0, 0],
        "s": [0.0, 10.0],
    }
    kw.update(over)
    return Snapshot(**kw)  # type: ignore[arg-type]


def test_snapshot_converts_and_broadcasts() -> None:
    snap = make()
    assert snap.n == 2
    assert snap.ids.dtype == np.int64 and snap.lane.dtype == np.int64
    np.testing.assert_array_equal(snap.length, [5.0, 5.0])
    assert snap.density_veh_km(200.0) == pytest.approx(10.0)


@pytest.mark.parametrize(
    ("over", "match"),
    [
        ({"ids": [1, 1]}, "unique"),
        ({"x": [0.0]}, "x must have shape"),
        ({"speed": [np.nan, 1.0]}, "speed must be finite"),
        ({"width": [2.0, 0.0]}, "width must be > 0"),
        ({"lane": [0.5, 1.0]}, "lane must hold integers"),
        ({"t_s": np.inf}, "t_s"),
    ],
)
def test_snapshot_rejects_bad_input(over: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make(**over)


def test_id_index_is_stable_in_order_of_first_sight() -> None:
    index = IdIndex()
    assert index.add(np.array([30, 10])).tolist() == [0, 1]
    assert index.add(np.array([10, 99, 30])).tolist() == [1, 2, 0]
    found_at, found = index.find(np.array([99, 5]))
    assert found.tolist() == [True, False] and found_at[0] == 2
    assert index.ids.tolist() == [30, 10, 99]
