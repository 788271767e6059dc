"""The reward of ``FlexCaptureEnv``: a weighted sum of separately reported terms.

``reward = sum(info["reward_terms"].values())``; each term is already weighted (its sign
included), so the dict shows what every objective contributed to this step. Weights are the
``reward_weights`` kwarg (a partial dict overrides :data:`DEFAULT_WEIGHTS`; every weight >= 0).
With dt the control period, s(x) = x^2 / (1 + x^2) a cost that grows quadratically for small x
and saturates at 1, and a the action:

==============  =============================================================  =======
term            per step                                                       weight
==============  =============================================================  =======
progress        + w (d_prev - d) / d_0, d = |hand - capture point|, until       1.0
                the grasp (potential-based shaping: sums to (d_0 - d_grasp)/d_0
                over an episode, so it cannot be farmed)
base_attitude   - w dt s(dtheta_0 / r_att), base attitude deviation            0.1
base_position   - w dt s(|dp_0| / r_pos), base drift from the start             0.1
base_rate       - w dt s(sqrt((|v_0| / r_vel)^2 + (omega_0 / r_rate)^2))          0.1
impact_peak     - w (rise of the episode's peak contact force this step) /       1.0
                F_max (sums to peak / F_max, F_max = capture.max_contact_force_N)
impact_over     - w min(1, max(0, F_step - F_th) / (F_max - F_th)), F_step the    1.0
                largest contact force this step, F_th = 0.25 F_max
vibration       - w dt s(V / 1e-3 J), V the links' strain energy                 0.1
effort          - w dt mean(a^2) (residual mode: the residual; torque mode: the   0.05
                torque over its limit)
capture         + w once, on the step the grasp closes                           5.0
success         + w once, when the mission ends captured and stabilised (DONE)   5.0
failure         - w once, when the mission fails (or the physics diverges)       10.0
==============  =============================================================  =======

Reasoning behind the defaults:

* The references r_att, r_pos, r_vel, r_rate inside the costs are the observation scales of
  base_attitude, base_position, base_velocity, base_rate (``observation.SCALES``: 0.05 rad,
  0.01 m, 0.005 m/s, 0.05 rad/s, or the env's ``observation_scales``): a deviation the size of a
  typical baseline excursion costs about half its weight.
* Every running cost is bounded by its weight per second, so all of them together cost at
  most 0.45 per second, < 5 over the ~10 s time limit of ``three_link``: no disturbance makes
  failing early (- 10) better than carrying on, and a captured-and-stabilised episode (+ 10
  plus up to 1 of progress) always beats a failed one.
* The running costs are per second (times dt), so episode totals do not depend on the control
  frequency. The impact terms are per event, not per second: a 20 ms impact matters as much as
  a long push.
* Capture and success are split so a policy gets a signal as soon as it grasps, before
  learning to stabilise; the failure penalty outweighs the capture bonus, so grasping and then
  breaking the force limit or failing to stabilise is worse than a careful timeout.
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numba import njit

from flexcapture_env.envs.observation import resolve_scales
from flexcapture_env.model.validation import overridden_numbers

#: term -> default weight (see the module docstring).
DEFAULT_WEIGHTS: dict[str, float] = {
    "progress": 1.0,
    "base_attitude": 0.1,
    "base_position": 0.1,
    "base_rate": 0.1,
    "impact_peak": 1.0,
    "impact_over": 1.0,
    "vibration": 0.1,
    "effort": 0.05,
    "capture": 5.0,
    "success": 5.0,
    "failure": 10.0,
}
TERMS = tuple(DEFAULT_WEIGHTS)
#: strain energy at which the vibration cost is half its weight [J]
VIBRATION_REF_J = 1e-3
#: impact_over threshold as a fraction of the force limit
IMPACT_THRESHOLD_FRACTION = 0.25

#: columns of the per-step reward input array (one row per robot), built by the env
INPUTS = (
    "progress",          # (d_prev - d) / d_0, zero after the grasp
    "base_attitude_dev",  # rad
    "base_position_dev",  # m
    "base_speed",        # |v_0| m/s
    "base_rate",         # omega_0 rad/s
    "peak_rise_N",       # rise of the running peak contact force this step
    "step_force_N",      # largest contact force this step
    "strain_energy_J",
    "effort",            # mean(a^2)
    "captured",          # 1 on the grasp step
    "succeeded",         # 1 on DONE
    "failed",            # 1 on failure
)
COL = {name: i for i, name in enumerate(INPUTS)}


def resolve_weights(weights: Mapping[str, float] | None) -> dict[str, float]:
    """The defaults updated by ``weights``; ValueError naming the valid terms for an unknown key,
    or for a negative / non-finite weight."""
    return overridden_numbers(DEFAULT_WEIGHTS, weights, kwarg="reward_weights", item="term", value="weight",
                              valid="valid terms", positive=False, note=" (the sign is fixed by the term)")


# input columns and term positions as compile-time constants of ``_evaluate``
_PROGRESS, _ATT, _POS, _SPEED, _RATE, _PEAK, _STEP_F, _STRAIN, _EFFORT, _CAPTURED, _SUCCEEDED, _FAILED = (
    COL[name] for name in INPUTS)
(_T_PROGRESS, _T_ATT, _T_POS, _T_RATE, _T_PEAK, _T_OVER, _T_VIB, _T_EFFORT, _T_CAPTURE, _T_SUCCESS,
 _T_FAILURE) = range(len(TERMS))


@njit(cache=True)
def _evaluate(x, w, dt, ref_att, ref_pos, ref_vel, ref_rate, f_threshold, f_max, out, total):
    """Fill ``out`` (N, len(TERMS)) with the weighted terms of the module docstring's table and
    ``total`` (N,) with their sum in TERMS order, one row per robot (``x``: (N, len(INPUTS)))."""
    for i in range(x.shape[0]):
        row = x[i]
        a = row[_ATT] / ref_att
        p = row[_POS] / ref_pos
        v = row[_SPEED] / ref_vel
        r = row[_RATE] / ref_rate
        br = np.sqrt(v * v + r * r)
        e = row[_STRAIN] / VIBRATION_REF_J
        over = min(max((row[_STEP_F] - f_threshold) / (f_max - f_threshold), 0.0), 1.0)
        out[i, _T_PROGRESS] = w[_T_PROGRESS] * row[_PROGRESS]
        out[i, _T_ATT] = -w[_T_ATT] * dt * (a * a / (1.0 + a * a))
        out[i, _T_POS] = -w[_T_POS] * dt * (p * p / (1.0 + p * p))
        out[i, _T_RATE] = -w[_T_RATE] * dt * (br * br / (1.0 + br * br))
        out[i, _T_PEAK] = -w[_T_PEAK] * row[_PEAK] / f_max
        out[i, _T_OVER] = -w[_T_OVER] * over
        out[i, _T_VIB] = -w[_T_VIB] * dt * (e * e / (1.0 + e * e))
        out[i, _T_EFFORT] = -w[_T_EFFORT] * dt * row[_EFFORT]
        out[i, _T_CAPTURE] = w[_T_CAPTURE] * row[_CAPTURED]
        out[i, _T_SUCCESS] = w[_T_SUCCESS] * row[_SUCCEEDED]
        out[i, _T_FAILURE] = -w[_T_FAILURE] * row[_FAILED]
        acc = 0.0
        for k in range(out.shape[1]):
            acc = acc + out[i, k]
        total[i] = acc


class RewardFunction:
    """Vectorised reward: ``evaluate(inputs)`` for an (N, len(INPUTS)) array -> (dict of (N,)
    arrays, (N,) totals); one compiled pass (``_evaluate``) for every robot."""

    def __init__(self, weights: Mapping[str, float] | None, control_period_s: float, max_contact_force_N: float,
                 scales: Mapping[str, float] | None = None):
        self.weights = resolve_weights(weights)
        self.scales = resolve_scales(scales)  # the observation scales: the cost references
        self.dt = float(control_period_s)
        self.f_max = float(max_contact_force_N)
        self.f_threshold = IMPACT_THRESHOLD_FRACTION * self.f_max
        self._w = np.array([self.weights[name] for name in TERMS])

    def evaluate(self, x: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """(terms, total): each term's (N,) array (views of one block) and their sum."""
        x = np.ascontiguousarray(x, dtype=float)
        out = np.empty((x.shape[0], len(TERMS)))
        total = np.empty(x.shape[0])
        ref = self.scales
        _evaluate(x, self._w, self.dt, ref["base_attitude"], ref["base_position"], ref["base_velocity"],
                  ref["base_rate"], self.f_threshold, self.f_max, out, total)
        return {name: out[:, i] for i, name in enumerate(TERMS)}, total

    @staticmethod
    def total(terms: Mapping[str, np.ndarray]) -> np.ndarray:
        """Sum of the terms, in the order of :data:`TERMS` (what ``evaluate`` returns as total)."""
        out = np.zeros_like(terms[TERMS[0]])
        for name in TERMS:
            out = out + terms[name]
        return out
