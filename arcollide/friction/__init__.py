"""Joint friction: models, friction files, and identification from sweep logs.

Public API
----------
evaluate(model_name, params, v)      friction torque [N m] of a named model
MODELS                               name -> FrictionModel (parameters, formula)
JointFriction, FrictionSet           identified friction in memory
load_friction(path), write_friction(path, fs)   the friction TOML of DESIGN.md
"""

from arcollide.friction.io import FrictionSet, JointFriction, load_friction, write_friction
from arcollide.friction.models import MODELS, FrictionModel, evaluate, get_model, static_level

__all__ = [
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
