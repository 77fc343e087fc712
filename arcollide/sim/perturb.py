"""The "true" robot: a nominal model with perturbed inertials, payload, rotor inertia.

A user's model is never exact. The simulator drives a true robot that differs
from the nominal one in ways a real arm does: link masses and inertias off by
up to a set fraction, centres of mass shifted, an unknown payload on the
flange, and reflected rotor inertia that a URDF usually lacks. The true
values go to the truth file; the nominal model is what the user's tools get.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arcollide.errors import SimError
from arcollide.robot.model import Inertial, RobotModel


@dataclass(frozen=True)
class Perturbation:
    """How a true robot was made from the nominal one.

    Attributes
    ----------
    mass_error : float
        Largest relative error of link masses (0.2 = 20 %).
    inertia_error : float
        Largest relative error of the links' second moments (per axis).
    com_shift : float
        Largest shift of a link's centre of mass per axis in m.
    payload_mass : float or None
        Payload at the flange in kg; ``None`` draws it uniformly from
        ``payload_range``; 0 means no payload.
    payload_range : tuple of float
        Range of the drawn payload mass in kg.
    rotor_error : float
        Largest relative error of the rotor inertia against the nominal.
    default_reflected_per_nm : float
        Where the nominal model has no rotor inertia, the true reflected
        rotor inertia ``J_m G^2`` is this many kg m^2 per N m of the joint's
        torque limit (0.005: 1.65 kg m^2 on a 330 N m shoulder, as the AR10's
        160:1 drives with 65 g cm^2 rotors give).
    """

    mass_error: float = 0.2
    inertia_error: float = 0.2
    com_shift: float = 0.02
    payload_mass: float | None = None
    payload_range: tuple[float, float] = (1.0, 2.0)
    rotor_error: float = 0.15
    default_reflected_per_nm: float = 0.005

    def __post_init__(self) -> None:
        for name in ("mass_error", "inertia_error", "rotor_error"):
            value = getattr(self, name)
            if not 0.0 <= value < 1.0:
                raise SimError(f"{name.replace('_', '-')} must be in [0, 1), got {value}")
        if self.com_shift < 0:
            raise SimError(f"com-shift must not be negative, got {self.com_shift}")
        if self.payload_mass is not None and self.payload_mass < 0:
            raise SimError(f"payload mass must not be negative, got {self.payload_mass}")
        lo, hi = self.payload_range
        if not 0.0 <= lo <= hi:
            raise SimError(f"payload range must be 0 <= low <= high, got {self.payload_range}")


def _perturbed_inertia(inertia: np.ndarray, factors: np.ndarray) -> np.ndarray:
    """Inertia whose mass distribution is stretched by ``sqrt(factors)`` per axis.

    Works on the second-moment matrix ``S = tr(I)/2 * 1 - I`` (positive
    semidefinite for every physical body): ``D S D`` with a positive diagonal D
    stays physical, so the perturbed inertia keeps the triangle inequalities.
    """
    second = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    d = np.diag(np.sqrt(factors))
    second = d @ second @ d
    return np.trace(second) * np.eye(3) - second


def perturb_model(
    nominal: RobotModel, perturbation: Perturbation | None = None, seed: int = 0
) -> tuple[RobotModel, dict]:
    """Make the true robot from a nominal model.

    Parameters
    ----------
    nominal : RobotModel
        The user's model.
    perturbation : Perturbation, optional
        Error sizes; defaults as documented in :class:`Perturbation`.
    seed : int
        Seed of every random draw (same seed, same robot).

    Returns
    -------
    true_model : RobotModel
        Perturbed links, payload merged into the last link, true rotor inertia.
    truth : dict
        ``links`` (per link name: mass, com, inertia vector true and nominal),
        ``payload`` (mass kg, com m and inertia kg m^2 in the flange frame),
        ``rotor_inertia`` (motor side, kg m^2) and ``reflected_inertia``
        (``J_m G^2``, kg m^2) per joint, true and nominal.
    """
    p = perturbation or Perturbation()
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x7275]))
    links = []
    link_truth = {}
    for joint in nominal.joints:
        nom = joint.link
        mass = nom.mass * (1.0 + rng.uniform(-p.mass_error, p.mass_error))
        com = nom.com + rng.uniform(-p.com_shift, p.com_shift, 3)
        factors = 1.0 + rng.uniform(-p.inertia_error, p.inertia_error, 3)
        inertia = _perturbed_inertia(nom.inertia, factors)
        true = Inertial(mass, com, inertia)
        links.append(true)
        link_truth[joint.name] = {
            "link": joint.link_name or joint.name,
            "mass": mass,
            "mass_nominal": nom.mass,
            "com": com.tolist(),
            "com_nominal": nom.com.tolist(),
            "inertia": true.inertia_vector().tolist(),
            "inertia_nominal": nom.inertia_vector().tolist(),
        }
    true_model = nominal.with_links(links)

    # Payload: a compact block some centimetres out from the flange.
    # Drawn even when the mass is given, so that the rest of the arm (centre of
    # mass of the block, rotor inertia) is the same arm: --payload-mass 0 is
    # this robot seed's arm with its payload taken off.
    drawn_mass = float(rng.uniform(*p.payload_range))
    payload_mass = drawn_mass if p.payload_mass is None else float(p.payload_mass)
    payload_com = np.array([rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02), rng.uniform(0.03, 0.08)])
    side = 0.08
    payload_inertia = np.eye(3) * payload_mass * side**2 / 6.0
    payload = Inertial(payload_mass, payload_com, payload_inertia)
    if payload_mass > 0:
        true_model = true_model.with_payload(payload)

    nominal_rotor = nominal.rotor_inertia
    gear = nominal.gear_ratio
    fallback = p.default_reflected_per_nm * np.where(np.isfinite(nominal.tau_max), nominal.tau_max, 100.0)
    base_rotor = np.where(nominal_rotor > 0, nominal_rotor, fallback / gear**2)
    rotor = base_rotor * (1.0 + rng.uniform(-p.rotor_error, p.rotor_error, nominal.n))
    true_model = true_model.with_rotor_inertia(rotor)

    truth = {
        "seed": int(seed),
        "mass_error": p.mass_error,
        "inertia_error": p.inertia_error,
        "com_shift": p.com_shift,
        "links": link_truth,
        "payload": {
            "mass": payload_mass,
            "com": payload_com.tolist(),
            "inertia": payload.inertia_vector().tolist(),
            "frame": "flange",
        },
        "rotor": {
            "joint_names": list(nominal.joint_names),
            "rotor_inertia": rotor.tolist(),
            "rotor_inertia_nominal": nominal_rotor.tolist(),
            "reflected_inertia": (rotor * gear**2).tolist(),
            "reflected_inertia_nominal": (nominal_rotor * gear**2).tolist(),
            "gear_ratio": gear.tolist(),
        },
    }
    return true_model, truth
