"""Argoverse 2 motion-forecasting scenarios (format ``av2``).

A scenario is a Parquet table ``scenario_<id>.parquet`` with one row per track and time step:

===================  =============================================================
column               read as
===================  =============================================================
``track_id``         vehicle id (text, numbered; ``info.id_labels`` keeps them)
``timestep``         frame; time = ``timestep`` x 0.1 s (Argoverse 2 is 10 Hz)
``position_x``,      centre of the road user [m]
``position_y``
``heading``          heading [rad]
``velocity_x``,      velocity [m/s]
``velocity_y``
``object_type``      road-user type: ``vehicle, pedestrian, motorcyclist, cyclist,
                     bus, static, background, construction, riderless_bicycle,
                     unknown`` (:data:`~socialrow.metrics.road_users.TYPE_ALIASES`)
===================  =============================================================

The other columns (``observed, object_category, scenario_id, start_timestamp,
end_timestamp, num_timestamps, focal_track_id, city``) are ignored. Argoverse 2 gives no
sizes: every road user gets its type's
:data:`~socialrow.metrics.road_users.DEFAULT_SIZE_M` (cars ``default_length_m`` x
``default_width_m``), said in one note. A NaN position is refused naming file, column and row.

The map, ``log_map_archive_<id>.json`` beside the scenario, is loaded by
:func:`socialrow.metrics.readers.read_trajectories` (see its ``map`` argument) with
:func:`socialrow.metrics.readers.maps.read_map`.
"""

from __future__ import annotations

import numpy as np

from socialrow.metrics.readers.columns import RawTable
from socialrow.metrics.readers.formats import (
    AV2_FRAME_RATE_HZ,
    FloatArray,
    IntArray,
    Prepared,
    type_codes_of,
    typed_default_sizes,
)


def prepare_av2(
    raw: RawTable,
    *,
    vehicle_id: IntArray,
    x_m: FloatArray,
    y_m: FloatArray,
    frame: FloatArray,
    lane: IntArray,
    scale: float,
    units: str,
    frame_rate_hz: float | None,
    default_size_m: tuple[float, float],
) -> Prepared:
    """Maps the fields of an Argoverse 2 scenario table to socialrow's frame.

    Args:
        raw: the fields read with ``FIELDS["av2"]``.
        vehicle_id: ``(R,)`` ids (numbered track ids).
        x_m: ``(R,)`` centre x [m]; ``y_m``: centre y [m] (already scaled).
        frame: ``(R,)`` time steps (checked integers).
        lane: ``(R,)`` lane ids (-1: the table gives none).
        scale: metres per unit of the file's lengths.
        units: the file's length unit.
        frame_rate_hz: overrides Argoverse 2's 10 Hz.
        default_size_m: (length, width) for cars [m].

    Returns:
        The prepared recording with road-user types and per-type sizes.

    Raises:
        TrajectoryError: on an ``object_type`` socialrow does not know.
    """
    codes = type_codes_of(raw)
    assert codes is not None  # a required field
    n = raw.num_rows
    length, width, others = typed_default_sizes(codes, n, default_size_m)
    rate = frame_rate_hz or AV2_FRAME_RATE_HZ
    heading, vx, vy = raw.get("heading"), raw.get("vx"), raw.get("vy")
    p = Prepared(
        raw,
        "av2",
        vehicle_id,
        x_m,
        y_m,
        length,
        width,
        lane,
        frame=frame,
        t_s=frame / rate,
        heading_rad=None if heading is None else np.asarray(heading, dtype=np.float64),
        vx_mps=None if vx is None else np.asarray(vx, dtype=np.float64) * scale,
        vy_mps=None if vy is None else np.asarray(vy, dtype=np.float64) * scale,
        frame_rate_hz=rate,
        units=units,
        agent_type=codes,
    )
    sizes = f"cars {default_size_m[0]:g} m x {default_size_m[1]:g} m"
    p.notes.append(
        "Argoverse 2 gives no sizes: per-type sizes assumed ("
        + ", ".join(s for s in (sizes, others) if s)
        + ")"
    )
    return p
