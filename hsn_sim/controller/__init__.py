"""The real-time controller: goals in, a simulated humanoid walking there.

Its parts, one job each: the goal queue (:mod:`.goals`), the planner (:mod:`.planner`: generator and
memory bank, and the stop into standing), the reference buffer (:mod:`.buffer`), the rewinder
(:mod:`.rewinder`), the log (:mod:`.log`) and the loop that wires them (:mod:`.loop`). Its set-up
(:mod:`.setup`: the generator, bank and policy that the CLI, training, scripts and tests share), its
training environment ``hsn_sim/ControlTrack-v0`` (:mod:`.env`), random pushes (:mod:`.pushes`) and
the saving of what it simulated (:mod:`.recording`) live here too.
"""

from hsn_sim.controller.config import ControllerConfig, ZeroPolicy
from hsn_sim.controller.goals import (
    MAX_GOAL_DISTANCE,
    REACH_SPEED,
    GoalQueue,
    RandomGoals,
    check_goal_list,
    scenario_goals,
    scenario_time_limit,
)
from hsn_sim.controller.loop import Controller
from hsn_sim.controller.planner import PLAN_REACH

__all__ = [
    "MAX_GOAL_DISTANCE",
    "PLAN_REACH",
    "REACH_SPEED",
    "Controller",
    "ControllerConfig",
    "GoalQueue",
    "RandomGoals",
    "ZeroPolicy",
    "check_goal_list",
    "scenario_goals",
    "scenario_time_limit",
]
