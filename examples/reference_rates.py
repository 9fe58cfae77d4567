"""Human reference rates next to the agents': every real recording of the workspace's
``shared/data/`` scored by ``socialrow score``, and ``idm``, ``aggressive`` and ``sf-hldm``
evaluated on the scenario that matches it (motorways → ``highway``, urban intersections →
``intersection``), all put as exposure-based rates — committed ROW violations, yield failures
and headway intrusions per vehicle-km, the share of time at THW < 1 s, the minimum-PET median.

    python examples/reference_rates.py                       # 20 episodes per agent
    python examples/reference_rates.py --episodes 100 --out results/reference

Writes ``reference_rates.md`` (the README's table), ``reference_rates.json`` and
``recordings.md`` (docs/scoring.md's table of the recordings) under ``--out``. ``sf-hldm``
was trained on the highway only and runs there only (``socialrow evaluate`` refuses it
elsewhere). CommonRoad files need ``pip install 'socialrow[commonroad]'`` and are left out
without it.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from socialrow.cli import main as socialrow_cli
from socialrow.metrics.readers import TrajectoryError
from socialrow.metrics.scoring import score_trajectories

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
RECORDINGS: tuple[tuple[str, str, str], ...] = (
    ("NGSIM US-101, 370 lane changers", "ngsim-us101/ngsim_data_part_370_vehicles.tar.gz",
     "highway"),
    ("NGSIM I-80, 142 follower-leader pairs", "ngsim-i80-pairs/i80_pairs.parquet", "highway"),
    ("CommonRoad USA_US101-4_1_T-1", "commonroad-ngsim/USA_US101-4_1_T-1.xml", "highway"),
    ("CommonRoad USA_US101-3_3_T-1", "commonroad-ngsim/USA_US101-3_3_T-1.xml", "highway"),
    ("INTERACTION DR_USA_Intersection_EP0 (all-way stop, map)", "interaction-intersection",
     "intersection"),
    ("CommonRoad USA_Lanker-1_1_T-1 (Lankershim)", "commonroad-ngsim/USA_Lanker-1_1_T-1.xml",
     "intersection"),
    ("CommonRoad USA_Peach-4_8_T-1 (Peachtree)", "commonroad-ngsim/USA_Peach-4_8_T-1.xml",
     "intersection"),
)  # fmt: skip
AGENTS: dict[str, tuple[str, ...]] = {
    "highway": ("idm", "aggressive", "sf-hldm"),
    "intersection": ("idm", "aggressive"),
}
COLUMNS: tuple[tuple[str, str, int], ...] = (
    ("vehicle_km", "veh-km", 1),
    ("row_violations_per_vehicle_km", "ROW violations / veh-km", 2),
    ("yield_failures_per_vehicle_km", "yield failures / veh-km", 2),
    ("headway_intrusions_per_vehicle_km", "headway intrusions / veh-km", 2),
    ("share_thw_below_1s", "time at THW < 1 s", 3),
    ("min_pet_p50_s", "median min PET (s)", 2),
)


def recorded(name: str, rel: str, scenario: str) -> dict[str, Any] | None:
    """The summary of one recording (``None`` where it cannot be read here)."""
    try:
        sc = score_trajectories(SHARED / rel)
    except TrajectoryError as exc:
        print(f"skipped {rel}: {exc}")
        return None
    s = sc.summary()
    row = {"who": f"human: {name}", "scenario": scenario, "lanes": s["lane_source"]}
    row.update({k: s.get(k) for k, _, _ in COLUMNS if k in s})
    row["min_pet_p50_s"] = (s.get("min_pet") or {}).get("p50_s")
    row["rules"] = "map rules" if s.get("priority_rules") else "geometric"
    return row


def simulated(scenario: str, episodes: int, out: Path) -> list[dict[str, Any]]:
    """The summary rows of ``socialrow evaluate`` of the scenario's agents (medium density)."""
    target = out / f"evaluate-{scenario}"
    args = ["evaluate", "--scenario", scenario, "--density", "medium", "--episodes", str(episodes)]
    args += ["--seed", "0", "--each", "--out", str(target)]
    for agent in AGENTS[scenario]:
        args += ["--agent", agent]
    code = socialrow_cli(args)
    if code not in (0, None):
        raise SystemExit(f"socialrow {' '.join(args)} failed ({code})")
    rows = json.loads((target / "summary.json").read_text())
    out_rows = []
    for r in rows:
        row = {"who": f"agent: {r['agent']}", "scenario": scenario, "lanes": "simulator"}
        row.update({k: r.get(k) for k, _, _ in COLUMNS})
        row["rules"] = "lane priorities" if scenario != "highway" else "geometric"
        out_rows.append(row)
    return out_rows


def recordings_table() -> str:
    """Every recording's headline figures (docs/scoring.md's table), timed."""
    import time

    head = (
        "| recording | format | vehicles (types) | obstacles | frames | lanes | ρ auto (veh/km) "
        "| ROW violations | yield failures | headway intrusions | median min THW (s) "
        "| PETs (< 1 s) | lane changes | time (s) |"
    )
    lines = [head, "|" + "---|" * 14]
    extra = [("INTERACTION, vehicles only", "interaction-intersection/vehicle_tracks_000.csv")]
    for name, rel in [(n, r) for n, r, _ in RECORDINGS] + extra:
        t0 = time.perf_counter()
        try:
            sc = score_trajectories(SHARED / rel)
        except TrajectoryError as exc:
            print(f"skipped {rel}: {exc}")
            continue
        took = time.perf_counter() - t0
        s = sc.summary()
        types = ", ".join(f"{k} {v}" for k, v in (s.get("types") or {}).items() if v)
        obstacles = ", ".join(f"{k} {v}" for k, v in sc.obstacles.items()) or "–"
        short = sum(p < 1.0 for p in sc.pet_s)
        lines.append(
            f"| {name} | {s['format']} | {s['vehicles']} ({types}) | {obstacles} "
            f"| {s['frames']:,} | {s['lanes']} {s['lane_source']} | {s['density_veh_km']:.1f} "
            f"| {s['row_violations']} | {s['yield_failures']} | {s['headway_intrusions']} "
            f"| {cell(s['median_min_thw_s'], 2)} | {len(sc.pet_s)} ({short}) "
            f"| {s['lane_changes']} | {took:.2f} |"
        )
    return "\n".join(lines) + "\n"


def cell(value: Any, digits: int) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return f"{value:.{digits}f}"


def markdown(rows: list[dict[str, Any]]) -> str:
    head = ["scenario", "who", "lanes", "charge", *(label for _, label, _ in COLUMNS)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        values = [cell(r.get(k), d) for k, _, d in COLUMNS]
        lines.append(
            "| " + " | ".join([r["scenario"], r["who"], r["lanes"], r["rules"], *values]) + " |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20, help="episodes per agent")
    parser.add_argument("--out", type=Path, default=Path("results/reference"))
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    for scenario in ("highway", "intersection"):
        for name, rel, scen in RECORDINGS:
            if scen == scenario and (row := recorded(name, rel, scenario)) is not None:
                rows.append(row)
        rows.extend(simulated(scenario, args.episodes, args.out))
    (args.out / "reference_rates.json").write_text(json.dumps(rows, indent=1, default=str))
    table = markdown(rows)
    (args.out / "reference_rates.md").write_text(table)
    print(table)
    recordings = recordings_table()
    (args.out / "recordings.md").write_text(recordings)
    print(recordings)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
