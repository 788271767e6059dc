"""Phase 1 of the mission for a moving target: estimate its motion from noisy pose measurements.

Before the approach the robot's camera tracks the target (the paper's phase 1, "observe"): a
pose measurement (x, y, theta) of the target every ``sample_period_s`` over the last
``window_s`` seconds up to the start of the approach (t = 0), each with independent Gaussian
errors of std ``position_noise_m`` per axis and ``angle_noise_rad``. A free target coasts (no
force: its centre of mass moves on a straight line at constant velocity, it turns at a constant
rate), so each coordinate is a straight line in time, and the least-squares line through the
samples is the best linear unbiased estimate of its value at t = 0 and of its rate (Gauss-Markov).
With N samples at times t_k, centred S_tt = sum (t_k - mean t)^2, the rate's standard error is
sigma / sqrt(S_tt) and the value's at t = 0 is sigma sqrt(1 / N + mean(t)^2 / S_tt)
(``TrackingSensor.standard_errors``). The defaults, 101 samples over 10 s, give rate errors of
0.034 x the noise per second and errors of the pose at t = 0 of 0.20 x the noise.

``estimate_target`` returns a ``TargetBody`` with the estimated pose and velocity: what the
baseline plans its intercept on (``CaptureMission(..., aimed=...)``); the world keeps the truth.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from flexcapture_env.model.target import TargetBody

#: the tracking window before the approach [s] and the measurement period [s]: a camera at 10 Hz
#: watching the target for 10 s (phase 1 of a capture is slow; the approach itself takes 5-30 s)
DEFAULT_WINDOW_S = 10.0
DEFAULT_SAMPLE_PERIOD_S = 0.1


@dataclass(frozen=True)
class TrackingSensor:
    """The target tracker of phase 1 (module docstring); noise stds in m and rad."""

    position_noise_m: float
    angle_noise_rad: float
    window_s: float = DEFAULT_WINDOW_S
    sample_period_s: float = DEFAULT_SAMPLE_PERIOD_S

    def __post_init__(self):
        for name in ("position_noise_m", "angle_noise_rad"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"TrackingSensor.{name} must be a finite std >= 0, got {value!r}")
        if not (self.sample_period_s > 0.0 and self.window_s >= self.sample_period_s):
            raise ValueError(f"TrackingSensor needs sample_period_s > 0 and window_s >= sample_period_s (at least "
                             f"two samples), got {self.sample_period_s!r} and {self.window_s!r}")

    @property
    def exact(self) -> bool:
        return self.position_noise_m == 0.0 and self.angle_noise_rad == 0.0

    def sample_times(self) -> np.ndarray:
        """The measurement times [s], the last at the start of the approach (t = 0)."""
        n = int(np.floor(self.window_s / self.sample_period_s + 1e-9)) + 1
        return (np.arange(n) - (n - 1)) * self.sample_period_s

    def standard_errors(self) -> tuple[np.ndarray, np.ndarray]:
        """(std of the estimated pose at t = 0, std of the estimated rates) for (x, y, theta)."""
        t = self.sample_times()
        s_tt = float(np.sum((t - t.mean()) ** 2))
        sigma = np.array([self.position_noise_m, self.position_noise_m, self.angle_noise_rad])
        return sigma * np.sqrt(1.0 / t.size + t.mean() ** 2 / s_tt), sigma / np.sqrt(s_tt)


def measure_track(target: TargetBody, sensor: TrackingSensor,
                  rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(times (N,) [s], measured poses (N, 3)) of the coasting ``target`` over the window that ends
    at its current state; draws 3 N normals from ``rng``."""
    t = sensor.sample_times()
    truth = target.pose[None, :] + t[:, None] * target.velocity[None, :]
    sigma = np.array([sensor.position_noise_m, sensor.position_noise_m, sensor.angle_noise_rad])
    return t, truth + rng.standard_normal(truth.shape) * sigma


def fit_track(t: np.ndarray, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares straight lines through the samples: (pose at t = 0, rates) (module docstring)."""
    design = np.column_stack([np.ones_like(t), t])
    coef, *_ = np.linalg.lstsq(design, poses, rcond=None)
    return coef[0], coef[1]


def estimate_target(target: TargetBody, sensor: TrackingSensor, rng: np.random.Generator) -> TargetBody:
    """The target as phase 1 sees it: pose and velocity fitted to noisy measurements of its track."""
    pose, velocity = fit_track(*measure_track(target, sensor, rng))
    return dataclasses.replace(target, pose=pose, velocity=velocity)
