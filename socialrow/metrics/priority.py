"""Who had priority in a right-of-way event, and the yield failures that follow from it.

The paper's charge is geometric (:mod:`socialrow.metrics.violations`): whoever entered the
other's A_ROW across its lateral sides committed the violation. Where the road has rules, each
event also records which of the two vehicles had priority, decided per pair (owner j, intruder
i) by the first rule that separates them:

1. **Lane priority.** The vehicle on the lane with the higher priority level has priority
   (highway-env's ``lane.priority``: intersection-v0 gives 3 to the horizontal road's straight
   lanes and right turns, 2 to its left turns, 1 and 0 to the vertical road's).
2. **Keep your lane.** On equal priorities, a vehicle that keeps its lane has priority over one
   that is changing lanes or merging (its target lane is another lane of the same road): the
   on-ramp of merge-v0 and every cut-in.
3. **Right before left.** Otherwise, when the paths cross (the headings differ by more than
   ``crossing_angle_rad`` from parallel and from opposite, 20° by default, the angle at
   which :mod:`socialrow.metrics.pet` counts lanes as crossing), the vehicle approaching from the
   other's right has priority. "Right" follows highway-env's convention: x forward, y drawn
   downwards, so a vehicle heading θ has its right at θ + π/2 (lane 0 is the leftmost lane).
   Pass ``right_hand=-1`` for y-up recordings.
4. **Tie.** Otherwise (same road, same behaviour) the owner — the vehicle whose A_ROW was
   entered — has priority, so the charge is the geometric one.

Priority is judged for every violation event and for the headway intrusions between vehicles
whose paths cross (:func:`paths_cross`: a vehicle driving into the side of a crossing one);
a headway intrusion along one path (a follower closing in) is a matter of headway, not of
priority.

Under *priority attribution* the vehicle without priority is responsible for the event: an
entry of i into the box of j is a **yield failure** of i when j had priority, and of j when i
had it (j was where it had to yield). On a single road with lane changes both charges agree.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from socialrow.metrics.geometry import FloatArray, IntArray, _as_int_vector, _as_vector
from socialrow.metrics.pet import MIN_CROSSING_ANGLE_RAD

Attribution = Literal["geometric", "priority"]
"""Who is charged with an A_ROW violation: the geometric intruder (the paper) or the vehicle
without priority (:func:`owner_has_priority`)."""


def owner_has_priority(
    owner_priority: ArrayLike,
    intruder_priority: ArrayLike,
    owner_changing: ArrayLike,
    intruder_changing: ArrayLike,
    owner_heading: ArrayLike,
    intruder_heading: ArrayLike,
    *,
    crossing_angle_rad: float = MIN_CROSSING_ANGLE_RAD,
    right_hand: int = 1,
) -> NDArray[np.bool_]:
    """Whether the owner j of each event had priority over its intruder i (module rules 1–4).

    Args:
        owner_priority: ``(K,)`` integer priority level of j's lane (higher wins).
        intruder_priority: ``(K,)`` priority level of i's lane.
        owner_changing: ``(K,)`` bool, j is changing lanes or merging.
        intruder_changing: ``(K,)`` bool, i is changing lanes or merging.
        owner_heading: ``(K,)`` j's heading [rad].
        intruder_heading: ``(K,)`` i's heading [rad].
        crossing_angle_rad: headings closer than this to parallel or opposite do not cross
            [rad], in ``(0, π/2)``.
        right_hand: +1 when a vehicle's right is at heading + π/2 (highway-env, y down), -1
            when it is at heading − π/2 (y up).

    Returns:
        ``(K,)`` bool: True where j had priority, False where i had it.

    Raises:
        ValueError: on mismatched shapes, NaN/inf or out-of-range parameters.
    """
    pj, pi, cj, ci, hj, hi = _events(
        owner_priority, intruder_priority, owner_changing, intruder_changing, owner_heading,
        intruder_heading, crossing_angle_rad,
    )  # fmt: skip
    if right_hand not in (1, -1):
        raise ValueError(f"right_hand must be 1 or -1, got {right_hand}")
    # sin of the intruder's heading relative to the owner's: its motion across the owner's path
    # (positive = towards the owner's right in y-down coordinates)
    cross = right_hand * np.sin(hi - hj)
    crossing = _crossing(hj, hi, crossing_angle_rad)
    # i heading towards j's left came from j's right: i has priority
    intruder_from_right = crossing & (cross < 0.0)
    out = np.where(
        pj != pi,
        pj > pi,
        np.where(cj != ci, ci, ~intruder_from_right),
    )
    result: NDArray[np.bool_] = out.astype(bool)
    return result


RULES: tuple[str, ...] = ("lane_priority", "keep_lane", "right_before_left", "tie", "none")
"""The rule that decided an event's priority (module rules 1–4), ``none`` on a road without
priorities (a single road: the charge is the geometric one)."""


def priority_rules(
    owner_priority: ArrayLike,
    intruder_priority: ArrayLike,
    owner_changing: ArrayLike,
    intruder_changing: ArrayLike,
    owner_heading: ArrayLike,
    intruder_heading: ArrayLike,
    *,
    crossing_angle_rad: float = MIN_CROSSING_ANGLE_RAD,
) -> IntArray:
    """Which rule of the module decides each event of :func:`owner_has_priority`.

    Returns:
        ``(K,)`` int64 indices into :data:`RULES` (0 lane priority, 1 keep your lane, 2 right
        before left, 3 tie).
    """
    pj, pi, cj, ci, hj, hi = _events(
        owner_priority, intruder_priority, owner_changing, intruder_changing, owner_heading,
        intruder_heading, crossing_angle_rad,
    )  # fmt: skip
    crossing = _crossing(hj, hi, crossing_angle_rad)
    out: IntArray = np.where(pj != pi, 0, np.where(cj != ci, 1, np.where(crossing, 2, 3)))
    return out.astype(np.int64)


def paths_cross(
    heading_a: ArrayLike,
    heading_b: ArrayLike,
    *,
    crossing_angle_rad: float = MIN_CROSSING_ANGLE_RAD,
) -> NDArray[np.bool_]:
    """Whether two vehicles' headings cross: more than ``crossing_angle_rad`` from parallel and
    from opposite.

    Args:
        heading_a: ``(K,)`` headings [rad]; ``heading_b``: ``(K,)`` headings [rad].
        crossing_angle_rad: threshold [rad], in ``(0, π/2)``.

    Returns:
        ``(K,)`` bool.
    """
    ha = _as_vector("heading_a", heading_a)
    hb = _as_vector("heading_b", heading_b, ha.shape[0])
    if not (0.0 < crossing_angle_rad < 0.5 * np.pi):
        raise ValueError(f"crossing_angle_rad must be in (0, pi/2), got {crossing_angle_rad}")
    return _crossing(ha, hb, crossing_angle_rad)


def _crossing(ha: FloatArray, hb: FloatArray, angle: float) -> NDArray[np.bool_]:
    """:func:`paths_cross` on validated arrays."""
    out: NDArray[np.bool_] = np.abs(np.sin(hb - ha)) > np.sin(angle)
    return out


def yield_failure_ids(
    owner_id: ArrayLike, intruder_id: ArrayLike, owner_priority: ArrayLike
) -> IntArray:
    """The vehicle charged under priority attribution: the one without priority.

    Args:
        owner_id: ``(K,)`` ids of the owners j.
        intruder_id: ``(K,)`` ids of the intruders i.
        owner_priority: ``(K,)`` bool, j had priority (:func:`owner_has_priority`).

    Returns:
        ``(K,)`` int64: i where j had priority, else j.
    """
    j = _as_int_vector("owner_id", owner_id)
    i = _as_int_vector("intruder_id", intruder_id, j.shape[0])
    p = _as_bool_vector("owner_priority", owner_priority, j.shape[0])
    out: IntArray = np.where(p, i, j)
    return out


def _events(
    owner_priority: ArrayLike,
    intruder_priority: ArrayLike,
    owner_changing: ArrayLike,
    intruder_changing: ArrayLike,
    owner_heading: ArrayLike,
    intruder_heading: ArrayLike,
    crossing_angle_rad: float,
) -> tuple[IntArray, IntArray, NDArray[np.bool_], NDArray[np.bool_], FloatArray, FloatArray]:
    """The validated ``(K,)`` arrays of :func:`owner_has_priority` and :func:`priority_rules`."""
    pj = _as_int_vector("owner_priority", owner_priority)
    k = pj.shape[0]
    pi = _as_int_vector("intruder_priority", intruder_priority, k)
    cj = _as_bool_vector("owner_changing", owner_changing, k)
    ci = _as_bool_vector("intruder_changing", intruder_changing, k)
    hj = _as_vector("owner_heading", owner_heading, k)
    hi = _as_vector("intruder_heading", intruder_heading, k)
    if not (0.0 < crossing_angle_rad < 0.5 * np.pi):
        raise ValueError(f"crossing_angle_rad must be in (0, pi/2), got {crossing_angle_rad}")
    return pj, pi, cj, ci, hj, hi


def _as_bool_vector(name: str, value: ArrayLike, n: int) -> NDArray[np.bool_]:
    """Validates a 1-D bool array of length ``n`` (scalars are broadcast)."""
    arr = np.asarray(value)
    if arr.ndim == 0:
        arr = np.full(n, bool(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
    if arr.dtype != np.bool_:
        if not np.isin(arr, (0, 1)).all():
            raise ValueError(f"{name} must be boolean")
        arr = arr.astype(bool)
    out: NDArray[np.bool_] = arr
    return out
