"""Joint friction: models, friction files, and identification from sweep logs.

Public API
----------
evaluate(model_name, params, v)      friction torque [N m] of a named model
MODELS                               name -> FrictionModel (parameters, formula)
JointFriction, FrictionSet           identified friction in memory
load_friction(path), write_friction(path, fs)   the friction TOML (docs/formats.md, Friction file)
fit_friction(logs, ...)              identification from sweep logs -> FrictionAnalysis
fit_model, fit_candidates            fits of models to (speed, friction) points
find_plateaus, pair_levels           sweep segmentation and symmetric difference
normalize_positions                  short-range levels onto the wide levels' positions

Figures of a friction identification are drawn by :mod:`arcollide.report.friction_plots`.
"""

from arcollide.friction.analysis import (
    FitSettings,
    FrictionAnalysis,
    GravityCheck,
    JointAnalysis,
    RobotGravity,
    fit_friction,
    gravity_check,
    robot_gravity,
)
from arcollide.friction.fit import ModelFit, fit_candidates, fit_model
from arcollide.friction.io import (
    FrictionSet,
    JointFriction,
    load_friction,
    write_friction,
)
from arcollide.friction.models import (
    MODELS,
    FrictionModel,
    evaluate,
    get_model,
    static_level,
)
from arcollide.friction.segment import Plateau, SegmentOptions, find_plateaus
from arcollide.friction.symmetric import SpeedLevel, normalize_positions, pair_levels

__all__ = [
    "FitSettings",
    "FrictionAnalysis",
    "GravityCheck",
    "JointAnalysis",
    "ModelFit",
    "RobotGravity",
    "Plateau",
    "SegmentOptions",
    "SpeedLevel",
    "find_plateaus",
    "fit_candidates",
    "fit_friction",
    "fit_model",
    "gravity_check",
    "normalize_positions",
    "pair_levels",
    "robot_gravity",
    "MODELS",
    "FrictionModel",
    "FrictionSet",
    "JointFriction",
    "evaluate",
    "get_model",
    "load_friction",
    "static_level",
    "write_friction",
]
