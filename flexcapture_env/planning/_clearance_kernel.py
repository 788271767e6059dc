"""Compiled (numba) twin of ``StandoffMission._match_links_clear``'s loop: the last link through a
handle match against the predicted target body, one call for all the check's samples.

At every sample time t_k the matched hand reference h_k (``_reference_kernel.matched_reference``),
the chord from h_k a link length towards the holding arm's elbow, and the body predicted at
pose0 + t_k v grown by the link clearance (``_contact_kernel.segment_crosses_body``): the same
formulas in the readable order. ``tests/test_tumbling_v1.py`` holds it equal to the readable path.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from flexcapture_env.planning._reference_kernel import matched_reference
from flexcapture_env.sim._contact_kernel import segment_crosses_body


@njit(cache=True)
def match_link_crosses_body(match, t, elbow, length_m, tgt, pose0, velocity):
    """Whether the last link's chord enters the body at any time of ``t`` (K,) [s]: ``match`` is
    ``HandleMatch.packed``, ``elbow`` (2,) [m], ``tgt`` the contact kernel's target parameters with
    the grown half sizes, ``pose0`` / ``velocity`` (3,) the predicted body's pose and rates."""
    p = np.empty(2)
    v = np.empty(2)
    a = np.empty(2)
    pose = np.empty(3)
    for k in range(t.size):
        tk = t[k]
        matched_reference(tk, match, p, v, a)
        tx = elbow[0] - p[0]
        ty = elbow[1] - p[1]
        n = math.hypot(tx, ty)
        for i in range(3):
            pose[i] = pose0[i] + tk * velocity[i]
        if segment_crosses_body(tgt, pose, p[0], p[1], p[0] + length_m * tx / n, p[1] + length_m * ty / n):
            return True
    return False
