"""Synthetic joint logs of a perturbed "true" robot, for tests, demos and users.

Public API:

* true robot: :class:`Perturbation`, :func:`perturb_model`, :func:`make_true_robot`;
* friction: :class:`LuGreParams`, :func:`default_lugre`, :func:`steady_state_friction`,
  :func:`bristle_step`, :func:`stribeck`;
* one log in memory: :func:`simulate_sweep_log`, :func:`simulate_collision_log`
  (-> :class:`SimulatedLog`), :func:`run_closed_loop` for custom references;
* sensors: :class:`SensorConfig`, :func:`sensor_model` (``clean`` or ``realistic``);
* sets on disk: :func:`simulate_sweeps`, :func:`simulate_collisions`,
  :func:`make_sample_data`; truth files: :func:`write_truth`, :func:`read_truth`.
"""

from arcollide.logs.phases import PHASES, motion_phases
from arcollide.sim.collisions import Collision, contact_sites, schedule_collisions
from arcollide.sim.datasets import (
    SimSettings,
    SimulatedLog,
    TrueRobot,
    default_home,
    make_true_robot,
    simulate_collision_log,
    simulate_sweep_log,
)
from arcollide.sim.engine import ControllerConfig, SimRun, run_closed_loop
from arcollide.sim.lugre import (
    LuGreParams,
    bristle_step,
    default_lugre,
    steady_state_friction,
    stribeck,
)
from arcollide.sim.output import read_truth, write_simulated, write_truth
from arcollide.sim.perturb import Perturbation, perturb_model
from arcollide.sim.plant import RigidBodyKernel
from arcollide.sim.sensors import REALISTIC, SENSOR_MODELS, SensorConfig, sensor_model
from arcollide.sim.sets import (
    make_sample_data,
    read_manifest,
    simulate_collisions,
    simulate_sweeps,
)
from arcollide.sim.trajectory import Reference, sample_moves

__all__ = [
    "PHASES", "REALISTIC", "SENSOR_MODELS", "Collision", "ControllerConfig", "LuGreParams", "Perturbation", "Reference",
    "RigidBodyKernel", "SensorConfig", "SimRun", "SimSettings", "SimulatedLog", "TrueRobot",
    "bristle_step", "contact_sites", "default_home", "default_lugre", "make_sample_data",
    "make_true_robot", "motion_phases", "perturb_model", "read_manifest", "read_truth",
    "run_closed_loop", "sample_moves", "schedule_collisions", "sensor_model", "simulate_collision_log",
    "simulate_collisions", "simulate_sweep_log", "simulate_sweeps", "steady_state_friction",
    "stribeck", "write_simulated", "write_truth",
]
