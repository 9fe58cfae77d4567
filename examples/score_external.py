"""Score a recorded NGSIM sample and plot every vehicle's path over time.

Reads a recording (by default the US-101 cut shipped with the tests: 24 lane-changing
vehicles, 10 Hz, metres), scores it with the same metrics as simulated episodes, prints the
headline figures and the five vehicles with the most ROW violations, and draws x (along the
road) against time, coloured by lane, with each ROW event marked where it started:
a red cross for a violation (at the intruder), an orange circle for a headway intrusion (at the
vehicle that closed in).

    python examples/score_external.py [RECORDING] [--out paths.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from socialrow.metrics.readers import read_trajectories
from socialrow.metrics.scoring import headway_series, score_trajectories

DEFAULT = Path(__file__).resolve().parents[1] / "tests" / "data" / "ngsim_us101_cut.tar.gz"

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("recording", nargs="?", type=Path, default=DEFAULT)
parser.add_argument("--out", type=Path, default=Path("score_external.png"))
args = parser.parse_args()

# 1. read once (format auto-detected), score, and get the per-row lanes scoring used
tracks = read_trajectories(args.recording)
scores = score_trajectories(tracks)
rows = headway_series(tracks)  # lane_id, leader_id, gap_m, thw_s, ttc_s of every row
print(
    f"{args.recording.name}: read as {tracks.info.format} "
    f"({'detected' if tracks.info.detected else 'given'}), lanes {scores.lane_source}"
)
for key, value in scores.summary().items():
    print(f"  {key}: {value}")
top = scores.vehicles.sort_by([("row_violations", "descending")]).slice(0, 5)
print(
    top.select(
        [
            "vehicle_id",
            "row_violations",
            "row_violations_suffered",
            "headway_intrusions",
            "min_thw_s",
            "lane_changes",
        ]
    )
    .to_pandas()
    .to_string()
)

# 2. paths over time, coloured by lane
t, x, vid = tracks.t_s, tracks.x_m, tracks.vehicle_id
lane = rows.column("lane_id").to_numpy()
fig, ax = plt.subplots(figsize=(11, 6), dpi=110)
order = np.lexsort((t, vid))
cmap = plt.get_cmap("tab10")
for v in np.unique(vid):
    sel = order[vid[order] == v]
    # one segment per stay in a lane, so a lane change shows as a change of colour
    cut = np.flatnonzero(np.diff(lane[sel])) + 1
    for seg in np.split(sel, cut):
        ax.plot(t[seg], x[seg], color=cmap(int(lane[seg[0]]) % 10), lw=0.9)

# 3. events where they started, at the vehicle charged with them
for ev in scores.events:
    at = np.flatnonzero((vid == ev.responsible_id) & np.isclose(t, ev.start_s))
    if at.size == 0:
        continue
    style = (
        dict(marker="x", color="red", s=40)
        if ev.kind == "violation"
        else dict(marker="o", facecolors="none", edgecolors="darkorange", s=40)
    )
    ax.scatter(t[at[0]], x[at[0]], zorder=3, **style)

handles = [plt.Line2D([], [], color=cmap(k % 10), label=f"lane {k}") for k in np.unique(lane)]
handles += [
    plt.Line2D([], [], marker="x", color="red", ls="", label="ROW violation (intruder)"),
    plt.Line2D(
        [],
        [],
        marker="o",
        mfc="none",
        mec="darkorange",
        ls="",
        label="headway intrusion (follower)",
    ),
]
ax.legend(handles=handles, loc="upper left", fontsize=8)
ax.set_xlabel("time t [s]")
ax.set_ylabel("x along the road [m]")
ax.set_title(
    f"{args.recording.name}: {scores.vehicles.num_rows} vehicles, "
    f"{sum(e.kind == 'violation' for e in scores.events)} ROW violations, "
    f"{sum(e.kind == 'headway_intrusion' for e in scores.events)} headway intrusions"
)
fig.tight_layout()
fig.savefig(args.out)
print(f"wrote {args.out}")
