"""The real-time controller: goals in, a simulated humanoid walking there.

Its parts, one job each: the goal queue (:mod:`.goals`), the planner (:mod:`.planner`: generator and
memory bank, and the stop into standing), the reference buffer (:mod:`.buffer`), the rewinder
(:mod:`.rewinder`), the log (:mod:`.log`), the loop that wires them (:mod:`.loop`) and a run of it
(:mod:`.run`). Its set-up (:mod:`.setup`: the generator, bank and policy that the CLI, training,
scripts and tests share), its training environments ``hsn_sim/ControlTrack-v1`` and ``-v0`` (:mod:`.env`), random
pushes (:mod:`.pushes`), the recording of what it simulated (:mod:`.recording`) and ``hsn-sim demo``
(:mod:`.demo`) live here too.
"""

import importlib

# Loaded on first use, so that the set-up's constants (what the command line needs to build its parser)
# come without torch and MuJoCo.
_EXPORTS = {
    "Controller": "loop",
    "ControllerConfig": "config",
    "ZeroPolicy": "config",
    "GoalQueue": "goals",
    "RandomGoals": "goals",
    "check_goal_list": "goals",
    "scenario_goals": "goals",
    "scenario_time_limit": "goals",
    "MAX_GOAL_DISTANCE": "goals",
    "REACH_SPEED": "goals",
    "PLAN_REACH": "planner",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'hsn_sim.controller' has no attribute {name!r}")
    return getattr(importlib.import_module(f"hsn_sim.controller.{_EXPORTS[name]}"), name)
