"""A mission's life, simulated or live: assembling robots, running, watching, the result.

- `node`: one robot's computer from a mission (KB, settings, agents): the one function both
  the simulated runner and a live robot process call;
- `monitor`: the observer of a run and the invariants every run keeps;
- `result`: `MissionResult` and its MRTA processes, built the same way for sim and live;
- `records`: attempts become training records;
- `simulate`: `run_mission`, a whole mission on the discrete-event runtime;
- `protocol`, `session`, `robot_process`, `world_process`, `team`: the same mission as live
  processes over zenoh (one per robot, one for the world, optionally a router).
"""

from bnmrta.mission.result import MissionResult, MrtaProcess
from bnmrta.mission.simulate import run_mission

__all__ = ["MissionResult", "MrtaProcess", "run_mission"]
