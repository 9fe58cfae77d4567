"""Spawning and recycling highway-env traffic at a given density.

The simulated stretch is a window of ``stretch_m`` metres centred on the live agents. Its
vehicle count is set by the density (vehicles/km, all lanes) and kept: an NPC that falls behind
the window is moved to its front (and one that leaves ahead is moved behind), into the first lane
with a free gap, so density is bounded while the local flow keeps varying. Recycled vehicles get
a new metrics id: to the metrics layer they are new vehicles.
"""

from __future__ import annotations

import itertools

import numpy as np
from highway_env.road.road import Road
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle

from socialrow.envs.config import EnvConfig
from socialrow.envs.vehicles import AgentVehicle

MIN_RECYCLE_GAP_M = 20.0
"""Free centre-to-centre distance needed to drop a recycled vehicle into a lane [m]."""


def _equilibrium_speed(gap_m: float, desired_mps: float) -> float:
    """Highest speed at which IDM's desired gap ``d0 + v·T`` fits the bumper gap [m/s]."""
    d0 = IDMVehicle.DISTANCE_WANTED - Vehicle.LENGTH
    return float(np.clip((gap_m - d0) / IDMVehicle.TIME_WANTED, 0.0, desired_mps))


def spawn(
    road: Road,
    config: EnvConfig,
    rng: np.random.Generator,
    centre_x_m: float,
    n_total: int | None = None,
) -> tuple[list[AgentVehicle], list[IDMVehicle]]:
    """Place ``n_total`` (default ``config.total_vehicles``) vehicles on the stretch around
    ``centre_x_m``.

    Vehicles are placed on the centre lines of the road's own lanes (``lane.position(s, 0)``,
    whatever their count and width). Each lane gets an even share, evenly spaced with ±15 %
    jitter; the agents take the slots
    nearest the centre. Initial speeds are drawn from the configured ranges and lowered to the
    IDM equilibrium speed of the gap ahead, so dense traffic starts congested, not crashing.

    Returns:
        The agent vehicles (in order ``vehicle_0 …``) and the NPC vehicles.
    """
    lanes = road.network.graph["0"]["1"]
    n_lanes = len(lanes)  # the road's lanes (``config.lanes_count`` of them)
    n_total = config.total_vehicles if n_total is None else int(n_total)
    counts = np.full(n_lanes, n_total // n_lanes)
    counts[: n_total % n_lanes] += 1
    counts = counts[rng.permutation(n_lanes)]
    start = centre_x_m - config.stretch_m / 2
    slots: list[tuple[float, int, float]] = []  # (x, lane, gap ahead)
    for lane_id, count in enumerate(counts):
        if count == 0:
            continue
        spacing = config.stretch_m / count
        base = (np.arange(count) + 0.5) * spacing + rng.uniform(-0.15, 0.15, count) * spacing
        xs = np.sort(start + (base + rng.uniform(0, spacing)) % config.stretch_m)
        gaps = np.diff(np.append(xs, xs[0] + config.stretch_m)) - Vehicle.LENGTH
        slots.extend((float(x), lane_id, float(g)) for x, g in zip(xs, gaps, strict=True))
    order = np.argsort([abs(x - centre_x_m) for x, _, _ in slots], kind="stable")
    agent_slots = {int(i) for i in order[: config.n_agents]}
    npcs: list[IDMVehicle] = []
    by_slot: dict[int, AgentVehicle] = {}
    for k, (x, lane_id, gap) in enumerate(slots):
        lane = lanes[lane_id]
        position = lane.position(x - lane.start[0], 0.0)
        if k in agent_slots:
            speed = _equilibrium_speed(gap, rng.uniform(*config.agent_speed_range_mps))
            agent = AgentVehicle(road, position, lane.heading_at(0.0), speed)
            by_slot[k] = agent
            road.vehicles.append(agent)
        else:
            target = float(rng.uniform(*config.npc_speed_range_mps))
            speed = _equilibrium_speed(gap, float(rng.uniform(*config.npc_speed_range_mps)))
            npc = IDMVehicle(road, position, lane.heading_at(0.0), speed, target_speed=target)
            npc.randomize_behavior()
            npcs.append(npc)
            road.vehicles.append(npc)
    # vehicle_0 is the rearmost agent, ties broken by lane.
    agents = [by_slot[k] for k in sorted(agent_slots, key=lambda i: (slots[i][0], slots[i][1]))]
    return agents, npcs


def recycle(road: Road, config: EnvConfig, centre_x_m: float, remove: int = 0) -> list[Vehicle]:
    """Move NPCs that left the stretch around ``centre_x_m`` to its other end, onto the centre
    line of one of the road's lanes; the first ``remove`` of them leave the road instead (a
    falling density schedule).

    Returns:
        The vehicles that were moved (they should get new metrics ids).
    """
    half = config.stretch_m / 2
    lanes = road.network.graph["0"]["1"]
    moved: list[Vehicle] = []
    removed: list[Vehicle] = []
    xs = np.array([v.position[0] for v in road.vehicles])
    lane_ids = np.array([v.lane_index[2] for v in road.vehicles])
    for k, vehicle in enumerate(road.vehicles):
        if isinstance(vehicle, AgentVehicle) or vehicle.crashed:
            continue
        x = xs[k]
        if x < centre_x_m - half:
            new_x = x + config.stretch_m
        elif x > centre_x_m + half:
            new_x = x - config.stretch_m
        else:
            continue
        if remove > 0:
            removed.append(vehicle)
            remove -= 1
            continue
        preferred = int(vehicle.lane_index[2])
        for lane_id in sorted(range(len(lanes)), key=lambda i: (abs(i - preferred), i)):
            clear = np.all(np.abs(xs[lane_ids == lane_id] - new_x) >= MIN_RECYCLE_GAP_M)
            if clear:
                lane = lanes[lane_id]
                vehicle.position = lane.position(new_x - lane.start[0], 0.0)
                vehicle.heading = lane.heading_at(0.0)
                vehicle.on_state_update()
                vehicle.target_lane_index = vehicle.lane_index
                xs[k], lane_ids[k] = new_x, lane_id
                moved.append(vehicle)
                break
    for vehicle in removed:
        road.vehicles.remove(vehicle)
    if (moved or removed) and hasattr(road, "invalidate"):
        road.invalidate()
    return moved


MIN_INSERT_GAP_M = 12.0
"""Centre-to-centre distance a vehicle added by a rising density schedule keeps to the vehicles
ahead of and behind it in its lane [m] (a 5 m car, 7 m of bumper gap)."""


def add_to_window(
    road: Road, config: EnvConfig, rng: np.random.Generator, centre_x_m: float, n: int
) -> list[Vehicle]:
    """Add up to ``n`` IDM NPCs in the outer halves of the stretch around ``centre_x_m`` (a
    rising density schedule): each into the middle of the largest free gap of any lane whose
    middle lies more than a quarter stretch from the centre (away from the agents), if it
    leaves :data:`MIN_INSERT_GAP_M` to both neighbours; its speed is the IDM equilibrium speed
    of the gap ahead (at most a drawn target speed). Fewer when no gap is large enough.

    Returns:
        The new vehicles (in ``road.vehicles``; they need metrics ids).
    """
    half = config.stretch_m / 2
    lo, hi = centre_x_m - half, centre_x_m + half
    lanes = road.network.graph["0"]["1"]
    added: list[Vehicle] = []
    xs = [float(v.position[0]) for v in road.vehicles]
    lane_of = [int(v.lane_index[2]) for v in road.vehicles]
    per_lane = [
        sorted(x for x, k in zip(xs, lane_of, strict=True) if k == lane)
        for lane in range(len(lanes))
    ]
    for _ in range(n):
        best: tuple[float, int, float, float] | None = None  # (gap, lane, x, gap ahead)
        for lane_id in rng.permutation(len(lanes)).tolist():
            # the window's edges count as free road beyond them
            points = [lo - MIN_INSERT_GAP_M, *per_lane[lane_id], hi + MIN_INSERT_GAP_M]
            for a, b in itertools.pairwise(points):
                mid = 0.5 * (a + b)
                if abs(mid - centre_x_m) <= half / 2 or not lo <= mid <= hi:
                    continue
                if b - a >= 2 * MIN_INSERT_GAP_M and (best is None or b - a > best[0]):
                    best = (b - a, lane_id, mid, b - mid - Vehicle.LENGTH)
        if best is None:
            break
        _, lane_id, x, gap_ahead = best
        lane = lanes[lane_id]
        target = float(rng.uniform(*config.npc_speed_range_mps))
        speed = _equilibrium_speed(gap_ahead, target)
        npc = IDMVehicle(
            road, lane.position(x - lane.start[0], 0.0), lane.heading_at(0.0), speed,
            target_speed=target,
        )  # fmt: skip
        npc.randomize_behavior()
        road.vehicles.append(npc)
        added.append(npc)
        per_lane[lane_id] = sorted([*per_lane[lane_id], x])
    if added and hasattr(road, "invalidate"):
        road.invalidate()
    return added
