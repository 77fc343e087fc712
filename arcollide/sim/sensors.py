"""What a cobot's drives report: quantized encoders, filtered velocity, noisy torque.

Two sensor models, chosen by name with :func:`sensor_model` (``arcollide
simulate --sensors clean|realistic``); both are :class:`SensorConfig` values
and every field can be overridden.

``clean`` (the default, and what the bundled data in ``data/`` were made
with), per joint, the joint side unless said otherwise:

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

The samples themselves are taken at exact control instants in both models
(the plant is never sampled at the jittered times): the stamps carry the
jitter, the data do not.

``realistic`` has the levels measured on a real arm's log (a Franka Panda,
public exciting trajectory: 1 kHz, 7 joints, 21 s, collision-free), each
measured as the standard deviation of the signal minus a 31-sample
Savitzky-Golay fit (cubic) ("the SG measure"):

* velocity: the clean model's filtered encoder difference plus a noise
  process: white noise through the same drive filter (a first-order
  auto-regression, ``n_k = n_k-1 + beta (w_k - n_k-1)``, ``beta = dt /
  (velocity_tau + dt)``), of standard deviation ``velocity_noise`` =
  7.5 mrad/s after the filter. The SG measure of that process is 0.80 of
  its standard deviation (the filter's correlation of about 2.5 samples
  survives the 31-sample fit), 6.0 mrad/s: the middle of the real log's
  5-7 mrad/s, which it showed on every joint alike (so the same on every
  joint here; the clean model's velocity has 0.04-0.13 mrad/s by the same
  measure on collision-free motion, most of it motion, not noise). The
  noise is in the reported velocity only; the controller damps on the
  drive's filtered encoder difference. Fed back through this controller's
  damping it would put Kd times 7.5 mrad/s of noise on the torque: 0.1 to
  10.7 N m with the default true AR10's Kd of 14 to 1425 N m s/rad, up to 40
  times the real log's torque noise, which such a loop cannot have produced;
* torque: the clean model's (0.1 % of the torque limit, white, 1 mA
  steps). Its SG measure on collision-free motion is 0.32, 0.32, 0.15,
  0.054, 0.054, 0.054 N m on the AR10's joints: inside the real log's
  0.03-0.25 N m on joints 3-6 and 1.3 times its top on the 330 N m joints 1
  and 2 (the Panda's largest joints take 87 N m);
* time stamps: the samples are uniform, the stamps are not. A stamp is the
  sample's instant plus the clean jitter (20 us) as it reaches a recorder
  that sometimes stalls: with probability ``late_prob`` = 0.028 per sample
  a stall of Pareto-distributed length (smallest ``late_min`` = 0.5 ms,
  tail index ``late_shape`` = 2.4, at most ``late_max`` = 8 ms) delays it,
  and a recorder behind its queue stamps one sample every
  ``catch_up_step`` = 0.7 ms until it has caught up. On 20.5 s at 1 kHz
  this gives a step standard deviation of 0.18-0.21 ms, steps from 0.7 ms
  to 5.5-9.0 ms and 511-563 steps longer than 1.5 periods, the dropped
  samples' among them (six seeds); the real log: 0.2 ms, 0.7 to 8.8 ms, 504,
  with its positions advancing by exactly one period throughout (uniform
  samples, jittered stamps);
* dropped samples: ``drop_prob`` = 1e-3, single samples (one a second on
  average). The real log has none (its positions advance by one period at
  every step); they are there so that what reads a realistic log meets a
  gap of two periods as well as late stamps.

The encoder (position) is the clean one in both models; the real log's
figures above say nothing of its position noise.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from arcollide.errors import SimError

SENSOR_MODELS = ("clean", "realistic")
"""Names :func:`sensor_model` knows."""


@dataclass(frozen=True)
class SensorConfig:
    """Sensor and recording imperfections (see the module docstring for defaults).

    The defaults are the ``clean`` model; ``velocity_noise = 0`` and
    ``late_prob = 0`` switch the realistic parts off.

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
    velocity_noise : float
        Standard deviation in rad/s of the reported velocity's noise (white
        noise through the drive's velocity filter); 0: none.
    late_prob : float
        Probability per recorded sample that the recorder stalls (a late
        stamp); 0: stamps are the sample instants plus ``jitter``.
    late_min : float
        Shortest stall in s (the scale of the Pareto distribution).
    late_shape : float
        Tail index of the stall lengths' Pareto distribution (> 0; larger:
        fewer long stalls).
    late_max : float
        Longest stall in s.
    catch_up_step : float
        Time in s the recorder takes per sample while it works off a backlog;
        shorter than the log's period.
    """

    encoder_bits: int = 17
    velocity_tau: float = 0.002
    torque_noise_frac: float = 0.001
    current_lsb: float = 0.001
    jitter: float = 20e-6
    drop_prob: float = 1e-4
    velocity_noise: float = 0.0
    late_prob: float = 0.0
    late_min: float = 0.5e-3
    late_shape: float = 2.4
    late_max: float = 8e-3
    catch_up_step: float = 0.7e-3

    def __post_init__(self) -> None:
        if not 8 <= int(self.encoder_bits) <= 32:
            raise SimError(f"encoder bits must be between 8 and 32, got {self.encoder_bits}")
        for name in ("velocity_tau", "torque_noise_frac", "current_lsb", "jitter", "velocity_noise"):
            if getattr(self, name) < 0:
                raise SimError(f"{name.replace('_', '-')} must not be negative, got {getattr(self, name)}")
        if not 0.0 <= self.drop_prob < 0.5:
            raise SimError(f"drop probability must be in [0, 0.5), got {self.drop_prob}")
        if not 0.0 <= self.late_prob < 0.5:
            raise SimError(f"late-stamp probability must be in [0, 0.5), got {self.late_prob}")
        for name in ("late_min", "late_shape", "catch_up_step"):
            if not getattr(self, name) > 0:
                raise SimError(f"{name.replace('_', '-')} must be positive, got {getattr(self, name)}")
        if self.late_max < self.late_min:
            raise SimError(f"late-max ({self.late_max} s) must not be below late-min ({self.late_min} s)")

    @property
    def realistic_parts(self) -> bool:
        """Whether velocity noise or late stamps are on (fields beyond the clean model's)."""
        return self.velocity_noise > 0 or self.late_prob > 0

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


REALISTIC = SensorConfig(velocity_noise=7.5e-3, drop_prob=1e-3, late_prob=0.028)
"""The ``realistic`` model (levels and their sources: module docstring)."""


def sensor_model(name: str, **overrides) -> SensorConfig:
    """The named sensor model, with fields replaced by ``overrides`` (None: keep).

    Parameters
    ----------
    name : str
        ``clean`` or ``realistic``.
    **overrides
        :class:`SensorConfig` fields; a value of None keeps the model's.

    Raises
    ------
    SimError
        Unknown name or field, or a value out of range.
    """
    models = {"clean": SensorConfig(), "realistic": REALISTIC}
    if name not in models:
        raise SimError(f"unknown sensor model '{name}' (choose {', '.join(SENSOR_MODELS)})")
    fields = set(SensorConfig.__dataclass_fields__)
    unknown = sorted(set(overrides) - fields)
    if unknown:
        raise SimError(f"unknown sensor setting(s) {unknown}")
    return replace(models[name], **{k: v for k, v in overrides.items() if v is not None})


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


def drive_filter(white: np.ndarray, beta: float, y0: np.ndarray) -> np.ndarray:
    """The drive's first-order velocity filter ``y_k = y_k-1 + beta (x_k - y_k-1)`` on (N, n) input.

    Parameters
    ----------
    white : ndarray, shape (N, n)
        Input per control cycle, any unit U.
    beta : float
        Filter weight in (0, 1], ``dt / (velocity_tau + dt)``.
    y0 : ndarray, shape (n,)
        State before the first sample, unit U.

    Returns
    -------
    ndarray, shape (N, n)
        Unit U.
    """
    from scipy.signal import lfilter

    a = 1.0 - beta
    # lfilter's state for b = [beta], a = [1, -a]: z = a * y_-1
    return lfilter([beta], [1.0, -a], white, axis=0, zi=(a * np.asarray(y0, dtype=float))[None, :])[0]


def velocity_noise(n_samples: int, n_joints: int, dt: float, sensors: SensorConfig,
                   rng: np.random.Generator) -> np.ndarray:
    """Noise of the reported velocity in rad/s, (N, n): white noise through the drive filter.

    Scaled so that its stationary standard deviation is
    ``sensors.velocity_noise``, and started in its stationary state (no
    settling at the start of a log).

    Parameters
    ----------
    n_samples, n_joints : int
        Control cycles N and joints n.
    dt : float
        Control period in s.
    sensors : SensorConfig
    rng : numpy.random.Generator
    """
    beta = dt / (sensors.velocity_tau + dt)
    # stationary variance of the filter: beta / (2 - beta) times the input's
    white_sigma = sensors.velocity_noise * np.sqrt((2.0 - beta) / beta)
    white = rng.standard_normal((n_samples, n_joints)) * white_sigma
    start = rng.standard_normal(n_joints) * sensors.velocity_noise
    return drive_filter(white, beta, start)


def recorder_queue(arrival: np.ndarray, service: float) -> np.ndarray:
    """Stamps of a recorder that needs ``service`` seconds per sample: ``s_k = max(a_k, s_k-1 + service)``.

    Parameters
    ----------
    arrival : ndarray, shape (N,)
        Time in s each sample reaches the recorder (stall included).
    service : float
        Shortest step in s between two stamps.

    Returns
    -------
    ndarray, shape (N,)
        Stamps in s, increasing by at least ``service``.

    Notes
    -----
    With ``y_k = s_k - k service`` the recursion is ``y_k = max(a_k - k
    service, y_k-1)``: a running maximum, no loop.
    """
    offset = np.arange(arrival.size) * service
    return offset + np.maximum.accumulate(np.asarray(arrival, dtype=float) - offset)


def late_stamps(stamps: np.ndarray, period: float, sensors: SensorConfig, rng: np.random.Generator) -> np.ndarray:
    """Stamps as a stalling recorder writes them (see the module docstring), s, (N,).

    Parameters
    ----------
    stamps : ndarray, shape (N,)
        Arrival times in s of the recorded samples.
    period : float
        The log's sample period in s (the recorder must keep up with it).
    sensors : SensorConfig
    rng : numpy.random.Generator

    Raises
    ------
    SimError
        ``catch_up_step`` is not shorter than the period (the recorder would
        never work off a backlog).
    """
    if not sensors.catch_up_step < period:
        raise SimError(f"catch-up step ({sensors.catch_up_step} s) must be shorter than the "
                       f"log's period ({period} s)")
    n = stamps.size
    stalled = rng.random(n) < sensors.late_prob
    # Pareto: late_min * U^(-1/shape), U uniform in (0, 1]
    length = sensors.late_min * (1.0 - rng.random(n)) ** (-1.0 / sensors.late_shape)
    stall = np.where(stalled, np.minimum(length, sensors.late_max), 0.0)
    stall[0] = 0.0  # the first stamp stays the log's start
    return recorder_queue(stamps + stall, sensors.catch_up_step)
