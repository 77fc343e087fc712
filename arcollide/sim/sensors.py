"""What a cobot's drives report: quantized encoders, filtered velocity, noisy torque.

Defaults (per joint, the joint side unless said otherwise), all set by
:class:`SensorConfig`:

* position: a motor-side encoder of ``encoder_bits`` = 17 bits per motor
  turn read through the gear ratio G, so the joint-side step is
  ``2 pi / (2^17 G)`` (3.0e-7 rad at G = 160, 4.8e-7 rad at G = 100);
* velocity: the drive's filtered difference of the quantized position, a
  first-order low-pass with time constant ``velocity_tau`` = 2 ms;
* torque: from the measured motor current, ``i Kt G``, with white noise of
  ``torque_noise_frac`` = 0.1 % of the joint's torque limit (0.33 N m on the
  AR10's 330 N m shoulders, 0.056 N m on its wrists) and quantized to a
  current step of ``current_lsb`` = 1 mA (``Kt G`` times that: 0.022 N m on
  a shoulder); where the model has no torque constant, to 0.01 % of tau_max;
* time stamps: the 1 kHz cycle plus Gaussian jitter of ``jitter`` = 20 us
  (clipped to 0.3 ms so stamps stay increasing), and each sample dropped with
  probability ``drop_prob`` = 1e-4 (one every 10 s on average).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arcollide.errors import SimError


@dataclass(frozen=True)
class SensorConfig:
    """Sensor and recording imperfections (see the module docstring for defaults).

    Attributes
    ----------
    encoder_bits : int
        Motor-side encoder resolution in bits per motor revolution.
    velocity_tau : float
        Time constant in s of the drive's velocity filter (0: raw difference).
    torque_noise_frac : float
        Torque noise standard deviation as a fraction of tau_max.
    current_lsb : float
        Current quantization step in A (motor side).
    jitter : float
        Standard deviation in s of the time-stamp jitter.
    drop_prob : float
        Probability that a sample is missing from the log.
    """

    encoder_bits: int = 17
    velocity_tau: float = 0.002
    torque_noise_frac: float = 0.001
    current_lsb: float = 0.001
    jitter: float = 20e-6
    drop_prob: float = 1e-4

    def __post_init__(self) -> None:
        if not 8 <= int(self.encoder_bits) <= 32:
            raise SimError(f"encoder bits must be between 8 and 32, got {self.encoder_bits}")
        for name in ("velocity_tau", "torque_noise_frac", "current_lsb", "jitter"):
            if getattr(self, name) < 0:
                raise SimError(f"{name.replace('_', '-')} must not be negative, got {getattr(self, name)}")
        if not 0.0 <= self.drop_prob < 0.5:
            raise SimError(f"drop probability must be in [0, 0.5), got {self.drop_prob}")

    def position_step(self, gear_ratio: np.ndarray) -> np.ndarray:
        """Joint-side encoder step in rad, shape (n,)."""
        return 2.0 * np.pi / (2.0 ** int(self.encoder_bits) * np.asarray(gear_ratio, dtype=float))

    def torque_step(self, torque_constant, gear_ratio, tau_max) -> np.ndarray:
        """Joint-side torque quantization step in N m, shape (n,)."""
        kt = np.asarray(torque_constant, dtype=float)
        tau_max = np.where(np.isfinite(tau_max), tau_max, 100.0)
        step = self.current_lsb * kt * np.asarray(gear_ratio, dtype=float)
        return np.where(kt > 0, step, 1e-4 * tau_max)

    def torque_sigma(self, tau_max) -> np.ndarray:
        """Torque noise standard deviation in N m, shape (n,)."""
        tau_max = np.where(np.isfinite(tau_max), tau_max, 100.0)
        return self.torque_noise_frac * np.asarray(tau_max, dtype=float)


def quantize(x: np.ndarray, step: np.ndarray) -> np.ndarray:
    """Round to a multiple of ``step`` (where step > 0)."""
    step = np.asarray(step, dtype=float)
    safe = np.where(step > 0, step, 1.0)
    return np.where(step > 0, np.round(x / safe) * safe, x)


def measured_torque(tau: np.ndarray, sensors: SensorConfig, model, rng: np.random.Generator) -> np.ndarray:
    """Torque as the drive reports it: noise, then current quantization (N m, (N, n))."""
    sigma = sensors.torque_sigma(model.tau_max)
    step = sensors.torque_step(model.torque_constant, model.gear_ratio, model.tau_max)
    noisy = tau + rng.standard_normal(tau.shape) * sigma
    return quantize(noisy, step)


def stamps_and_keep(n_samples: int, dt: float, sensors: SensorConfig, rng: np.random.Generator):
    """Time stamps (s) with jitter and the mask of samples that reach the log."""
    ideal = np.arange(n_samples) * dt
    limit = min(0.3e-3, 0.3 * dt)
    jitter = np.clip(rng.standard_normal(n_samples) * sensors.jitter, -limit, limit)
    jitter[0] = 0.0  # the log's clock starts at 0 s (MCAP stamps cannot be negative)
    keep = rng.random(n_samples) >= sensors.drop_prob
    keep[0] = keep[-1] = True
    return ideal + jitter, keep
