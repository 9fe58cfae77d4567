"""The vectorized traffic engine: many highway worlds as NumPy arrays, stepped at once.

highway-env simulates each vehicle as a Python object (IDM/MOBIL decisions, neighbour scans
and collision checks per vehicle, O(N²) per step); this engine keeps B worlds × N vehicles in
arrays and runs the same models on all of them at once, as compiled (numba) loops:

* :mod:`.state` — the arrays (:class:`WorldState`);
* :mod:`.idm` — IDM and MOBIL: ``IDMVehicle``'s formulas and parameters;
* :mod:`.neighbours` — front/rear vehicles in every lane (``Road.neighbour_vehicles``);
* :mod:`.kinematics` — the lateral controller and vehicle constants;
* :mod:`.kernels` — the compiled loops: neighbours, MOBIL, IDM, the bicycle model,
  highway-env's swept oriented-box collision test, recycling;
* :mod:`.world` — :class:`BatchedWorld`: spawning, act, step, recycling, in list order;
* :mod:`.episode` — one world's observation, SCE reward, metrics and infos;
* :mod:`.parallel` — :class:`VectorizedHighwayEnv`, the PettingZoo env (B = 1);
* :mod:`.vector` — :class:`VectorEnv`, B worlds with per-agent arrays and auto-reset.

Faithfulness (``tests/envs/vectorized``): on random states the IDM accelerations, MOBIL
decisions, controller and one kinematic step equal highway-env's to 1e-9, and a world spawned
from the same seed follows the highway-env engine's trajectories.
"""

from socialrow.envs.vectorized.parallel import VectorizedHighwayEnv
from socialrow.envs.vectorized.state import WorldState
from socialrow.envs.vectorized.vector import VectorEnv
from socialrow.envs.vectorized.world import BatchedWorld

__all__ = ["BatchedWorld", "VectorEnv", "VectorizedHighwayEnv", "WorldState"]
