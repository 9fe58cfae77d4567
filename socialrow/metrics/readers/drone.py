"""The drone recordings of the highD family: inD, rounD and exiD (formats ``ind``, ``round``,
``exid``).

Each recording is an ``NN_tracks.csv`` with an ``NN_tracksMeta.csv`` (one row per track:
``trackId, class`` …) and an ``NN_recordingMeta.csv`` (``frameRate`` …) beside it. The three
datasets read alike:

==================  ===========================================================
tracks column       read as
==================  ===========================================================
``trackId``         vehicle id
``frame``           frame; time = frame / ``frameRate`` (25 Hz with a warning)
``xCenter``,        centre of the road user [m] (unlike highD's upper-left
``yCenter``         corner)
``heading``         heading [degrees], converted to radians
``length``,         size [m]; 0 (inD's pedestrians) or absent: the type's
``width``           :data:`~socialrow.metrics.road_users.DEFAULT_SIZE_M`, one warning
``xVelocity``,      velocity [m/s] (speed = its norm)
``yVelocity``
==================  ===========================================================

Other columns (``recordingId, trackLifetime``, accelerations, exiD's ``laneletId,
latLaneCenterOffset`` …) are ignored. The road-user type is the ``class`` of the tracks meta
file (``car, van, truck, truck_bus, bus, trailer, motorcycle, bicycle, pedestrian``); without
that file every road user is read as a car, with a warning.

Which of the three a file is cannot be told reliably from its columns or its
``locationId``: auto-detection reports ``exid`` where exiD's own columns (``laneletId`` or
``latLaneCenterOffset``) are present and ``ind`` otherwise; ``round`` only when asked for
(``format="round"``). Give the ``NN_tracks.csv`` file itself (a folder would also hold the
meta tables).
"""

from __future__ import annotations

import os

import numpy as np

from socialrow.metrics import road_users
from socialrow.metrics.readers.columns import RawTable
from socialrow.metrics.readers.formats import (
    HIGHD_FRAME_RATE_HZ,
    FloatArray,
    IntArray,
    Prepared,
    _recording_meta_rate,
    tracks_meta_types,
    typed_default_sizes,
)

DRONE_FRAME_RATE_HZ = HIGHD_FRAME_RATE_HZ
"""The drone recordings' usual frame rate, used where no ``NN_recordingMeta.csv`` gives one
[Hz]."""


def prepare_drone(
    raw: RawTable,
    fmt: str,
    *,
    label: str,
    vehicle_id: IntArray,
    x_m: FloatArray,
    y_m: FloatArray,
    frame: FloatArray | None,
    lane: IntArray,
    scale: float,
    units: str,
    frame_rate_hz: float | None,
    default_size_m: tuple[float, float],
) -> Prepared:
    """Maps the fields of an inD/rounD/exiD tracks file to socialrow's frame.

    Args:
        raw: the fields read with ``FIELDS["ind"]``.
        fmt: ``ind``, ``round`` or ``exid`` (recorded in ``info.format``).
        label: the tracks file (its meta files lie beside it).
        vehicle_id: ``(R,)`` track ids.
        x_m: ``(R,)`` centre x [m]; ``y_m``: centre y [m] (already scaled).
        frame: ``(R,)`` frame numbers (checked integers).
        lane: ``(R,)`` lane ids (-1: the drones give none).
        scale: metres per unit of the file's lengths.
        units: the file's length unit (``m`` or ``ft``).
        frame_rate_hz: the caller's frame rate, or ``None`` (``frameRate`` of the
            recording meta file, else :data:`DRONE_FRAME_RATE_HZ` with a warning).
        default_size_m: (length, width) for cars without a size [m].

    Returns:
        The prepared recording with road-user types.

    Raises:
        TrajectoryError: on a negative size, an unknown ``class`` in the tracks meta file.
    """
    warnings: list[str] = []
    n = raw.num_rows
    codes, why_types = tracks_meta_types(label, vehicle_id, "trackId")
    from_meta = codes is not None
    if codes is None:
        base = os.path.basename(label)
        meta = (
            base[: -len("_tracks.csv")] + "_tracksMeta.csv"
            if base.endswith("_tracks.csv")
            else "NN_tracksMeta.csv"
        )
        warnings.append(
            why_types
            or f"no {meta} beside the tracks file: every road user read as a car; give the "
            "tracks meta file (its class column) beside the tracks"
        )
        codes = np.zeros(n, dtype=np.int64)
    elif why_types:
        warnings.append(why_types)
    sizes: list[FloatArray] = []
    lacking = np.zeros(n, dtype=bool)
    for name in ("length", "width"):
        v = raw.get(name)
        if v is None:
            lacking[:] = True
            sizes.append(np.full(n, np.nan))
            continue
        arr = np.asarray(v, dtype=np.float64)
        negative = np.flatnonzero(arr < 0)
        if negative.size:
            i = int(negative[0])
            raise raw.error(name, i, f"value is {float(arr[i])!r}; expected a size >= 0")
        lacking |= arr <= 0
        sizes.append(arr * scale if scale != 1.0 else arr)
    length, width = sizes
    if lacking.any():
        dl, dw, _text = typed_default_sizes(codes, n, default_size_m)
        length = np.where(lacking, dl, length)
        width = np.where(lacking, dw, width)
        kinds = sorted({road_users.ROAD_USER_TYPES[int(c)] for c in np.unique(codes[lacking])})
        assumed = ", ".join(
            f"{t} {default_size_m[0] if t == 'car' else road_users.DEFAULT_SIZE_M[t][0]:g} m x "
            f"{default_size_m[1] if t == 'car' else road_users.DEFAULT_SIZE_M[t][1]:g} m"
            for t in kinds
        )
        count = int(np.unique(vehicle_id[lacking]).size)
        warnings.append(
            f"{count} road user(s) without a size (length/width 0 or absent, as inD gives "
            f"pedestrians): per-type sizes assumed ({assumed}); give length and width, or "
            "pass default_length_m=/default_width_m= for cars"
        )
    heading = raw.get("heading")
    assert heading is not None and frame is not None
    rate, why = frame_rate_hz, ""
    if rate is None:
        rate, why = _recording_meta_rate(label)
        if rate is None:
            rate = DRONE_FRAME_RATE_HZ
            warnings.append(why)
    vx, vy = raw.get("vx"), raw.get("vy")
    p = Prepared(
        raw,
        fmt,
        vehicle_id,
        x_m,
        y_m,
        length,
        width,
        lane,
        frame=frame,
        t_s=frame / rate,
        heading_rad=np.deg2rad(np.asarray(heading, dtype=np.float64)),
        vx_mps=None if vx is None else np.asarray(vx, dtype=np.float64) * scale,
        vy_mps=None if vy is None else np.asarray(vy, dtype=np.float64) * scale,
        frame_rate_hz=rate,
        frame_rate_assumed=bool(why),
        units=units,
        agent_type=codes,
    )
    p.notes.append("heading converted from degrees to radians")
    if from_meta:
        p.notes.append("road-user types from the class column of NN_tracksMeta.csv")
    p.warnings += warnings
    return p
