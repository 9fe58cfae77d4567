"""The vectorized traffic engine: many worlds as NumPy arrays, stepped at once.

highway-env simulates each vehicle as a Python object (IDM/MOBIL decisions, neighbour scans
and collision checks per vehicle, O(N²) per step); this engine keeps B worlds × N vehicles in
arrays and runs the same models on all of them at once, as compiled (numba) loops.

The highway (a straight multi-lane road in a moving window):

* :mod:`.state` — the arrays (:class:`WorldState`);
* :mod:`.idm` — IDM and MOBIL: ``IDMVehicle``'s formulas and parameters;
* :mod:`.neighbours` — front/rear vehicles in every lane (``Road.neighbour_vehicles``);
* :mod:`.kinematics` — the lateral controller and vehicle constants;
* :mod:`.kernels` — the compiled loops: neighbours, MOBIL, IDM, the bicycle model,
  highway-env's swept oriented-box collision test, recycling, same-lane leaders;
* :mod:`.world` — :class:`BatchedWorld`: spawning, act, step, recycling, in list order;
* :mod:`.episode` — one world's observation, SCE reward, metrics and infos;
* :mod:`.lean` — every world's observation, THW/TTC and SCE terms at once;
* :mod:`.row_layer` — the A_ROW layer (boxes, events, r_d, counts, recorder) of every world
  at once;
* :mod:`.parallel` — :class:`VectorizedHighwayEnv`, the PettingZoo env (B = 1);
* :mod:`.vector` — :class:`VectorEnv`, B worlds with per-agent arrays and auto-reset.

The network scenarios (merge, intersection, roundabout, town: lane graphs):

* :mod:`.lanes` — highway-env's lanes (straight, sine, circular) and lane graph as arrays;
* :mod:`.graph_kernels` — neighbours, IDM, MOBIL, lane-change policy, steering, route
  following on any lane graph;
* :mod:`.regulation` — ``RegulatedRoad``'s right-of-way rule;
* :mod:`.graph_state` — the arrays (:class:`~.graph_state.GraphState`), read from and viewed
  as highway-env roads;
* :mod:`.graph_world` — :class:`~.graph_world.GraphWorld`: act, the rule, step, collisions;
* :mod:`.graph_traffic` — ``NetworkScenario.maintain`` (leaving, crash clearing, spawning)
  and the agents' progress;
* :mod:`.graph_frame` — the episode layer's lane-graph frame from the arrays;
* :mod:`.network_row_layer` — the A_ROW tracker, priority verdicts, path leaders, recorder
  and PET inputs of every world at once (:class:`~.network_row_layer.NetworkRowLayer`);
* :mod:`.network_env` — :class:`~.network_env.VectorizedNetworkEnv` (B = 1);
* :mod:`.network_vector` — :class:`~.network_vector.NetworkVectorEnv` (B worlds).

Faithfulness (``tests/envs/vectorized``): on random states every decision and three
consecutive steps equal highway-env's to 1e-9, and whole episodes with the same seed equal
the highway-env engine's.
"""

from socialrow.envs.vectorized.parallel import VectorizedHighwayEnv
from socialrow.envs.vectorized.state import WorldState
from socialrow.envs.vectorized.vector import VectorEnv
from socialrow.envs.vectorized.world import BatchedWorld

__all__ = ["BatchedWorld", "VectorEnv", "VectorizedHighwayEnv", "WorldState"]
