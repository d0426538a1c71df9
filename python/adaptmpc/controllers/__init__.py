"""The controllers: what an episode drives (:class:`Controller`), the
receding-horizon planner they share (:mod:`~adaptmpc.controllers.mpc`), the
adaptive method (:class:`AdaptiveMPC`), the simulator's oracle
(:class:`~adaptmpc.controllers.oracle.OracleMPC`, needs MuJoCo; imported on
first use) and the zero-torque baseline."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from adaptmpc.controllers.adaptive import AdaptiveMPC, AdaptiveOptions, StepRecord
from adaptmpc.controllers.base import Controller, ZeroController
from adaptmpc.controllers.kinematics import KinematicsNotFinite, PointKinematics, StateLayout, kinematic_rows
from adaptmpc.controllers.mpc import DEFAULT_EXPLORE_SCALE, MPCOptions, RecedingHorizon
from adaptmpc.controllers.stages import Fallback, PlanStage

if TYPE_CHECKING:
    from adaptmpc.controllers.oracle import OracleMPC

__all__ = ["DEFAULT_EXPLORE_SCALE", "AdaptiveMPC", "AdaptiveOptions", "Controller", "Fallback", "KinematicsNotFinite",
           "MPCOptions", "OracleMPC", "PlanStage", "PointKinematics", "RecedingHorizon", "StateLayout", "StepRecord",
           "ZeroController", "kinematic_rows"]


def __getattr__(name: str) -> Any:
    if name == "OracleMPC":
        return importlib.import_module("adaptmpc.controllers.oracle").OracleMPC
    raise AttributeError(f"module 'adaptmpc.controllers' has no attribute {name!r}")
