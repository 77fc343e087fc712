"""Model identification: ``fit-model``, a less wrong robot model from the robot's own logs.

The package is shaped like :mod:`arcollide.friction`:

- :mod:`~arcollide.identify.regressor`: the dynamics as linear functions of
  the inertial parameters (momentum and bias regressors) and the base
  parameters, the combinations any motion determines;
- :mod:`~arcollide.identify.fit`: the momentum-form equations of
  collision-free windows and their physically consistent, regularized
  solution with standard errors and grouped (not identified) parameters;
- :mod:`~arcollide.identify.run`: the job, from log files to an identified
  model file and the before/after residual figures (what ``arcollide
  fit-model`` runs).

The model files themselves are written by :mod:`arcollide.robot.write`.
"""

from arcollide.identify.fit import IdentificationResult, KeyParameter, WindowData, identify, window_equations
from arcollide.identify.run import (
    RESIDUAL_GAIN,
    FitModelReport,
    LoadedLog,
    fit_model,
    format_key_parameters,
    free_motion_residual,
    load_logs,
    residual_with_mask,
    write_fitted_model,
)

__all__ = [
    "RESIDUAL_GAIN", "FitModelReport", "IdentificationResult", "KeyParameter", "LoadedLog", "WindowData",
    "fit_model", "format_key_parameters", "free_motion_residual", "identify", "load_logs", "residual_with_mask",
    "window_equations", "write_fitted_model",
]
