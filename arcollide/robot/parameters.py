"""The ten standard inertial parameters of a rigid body, and back.

A body's parameters in its own frame are

    pi = [m, m c_x, m c_y, m c_z, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]

(kg, kg m, kg m^2; rotational inertia about the frame *origin*, not the
COM). The dynamics are linear in them (:mod:`arcollide.identify.regressor`),
and the model files store what they give back as mass, COM and COM
inertia (:mod:`arcollide.robot.write`).
"""

from __future__ import annotations

import numpy as np

from arcollide.robot.model import Inertial

PARAMS_PER_BODY = 10
PARAM_NAMES = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")


def body_parameters(inertial: Inertial) -> np.ndarray:
    """The ten standard parameters of a body (inertia about its frame origin)."""
    m, c = inertial.mass, inertial.com
    i_o = inertial.inertia + m * (c @ c * np.eye(3) - np.outer(c, c))
    return np.array([m, *(m * c), i_o[0, 0], i_o[0, 1], i_o[0, 2], i_o[1, 1], i_o[1, 2], i_o[2, 2]])


def inertial_from_parameters(pi: np.ndarray) -> Inertial:
    """Mass, COM and COM inertia from ten standard parameters (mass must be > 0)."""
    m = float(pi[0])
    c = np.asarray(pi[1:4], dtype=float) / m
    i_o = np.array([[pi[4], pi[5], pi[6]], [pi[5], pi[7], pi[8]], [pi[6], pi[8], pi[9]]])
    return Inertial(m, c, i_o - m * (c @ c * np.eye(3) - np.outer(c, c)))


def pseudo_inertia(pi) -> np.ndarray:
    """4x4 pseudo-inertia matrix of ten parameters (PSD iff physically consistent).

    Wensing, Kim and Slotine (2017): ``[[Sigma, h], [h^T, m]]`` with
    ``Sigma = tr(I_O)/2 * 1 - I_O`` and ``h = m c``.
    """
    i_o = np.array([[pi[4], pi[5], pi[6]], [pi[5], pi[7], pi[8]], [pi[6], pi[8], pi[9]]])
    out = np.zeros((4, 4))
    out[:3, :3] = 0.5 * np.trace(i_o) * np.eye(3) - i_o
    out[:3, 3] = out[3, :3] = pi[1:4]
    out[3, 3] = pi[0]
    return out
