"""The standoff plan's choice of the meeting angle (``planning.standoff.standoff_candidates``, issue
24 acceptance 4: a reset and a re-plan within 5 ms) is the array form of the loop it replaced: the
same candidates in the same order with the same floats, over random targets.

Truth nobody here chose: the loop over the grid as it stood before the array form (commit 8bc9490),
frozen below verbatim (``reference_*``, renamed only): it is the reference, not the module.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from flexcapture_env.config import load_config
from flexcapture_env.model.robot import FlexibleSpaceRobot
from flexcapture_env.planning import standoff
from flexcapture_env.planning.inverse_kinematics import rigid_configuration
from flexcapture_env.planning.standoff import (
    HOLD_SETTLE_S,
    LINK_KEEP_M,
    MATCH_CHECK_FRACTIONS,
    PHI_GRID_STEP_RAD,
    REACH_MARGIN_M,
    StandoffCandidate,
    StandoffGeometry,
    standoff_candidates,
)

# ---------------------------------------------------------------- the frozen reference (8bc9490)

def reference_wrap_angle(a):
    """a wrapped to (-pi, pi] [rad] (arrays too)."""
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2.0 * np.pi)



def reference_segment_distance(a, b, p):
    """Distance [m] from points p (..., 2) to the segments a -> b (..., 2) (broadcast)."""
    d = b - a
    length2 = np.maximum(np.sum(d * d, axis=-1), 1e-300)
    s = np.clip(np.sum((p - a) * d, axis=-1) / length2, 0.0, 1.0)
    return np.hypot(*np.moveaxis(a + s[..., None] * d - p, -1, 0))


def reference_segments_cross_body(size_m, poses, a, b) -> np.ndarray:
    """``model.target.segment_crosses_body`` for arrays: segments a -> b (..., 2) against bodies at
    poses (..., 3) (slab test in the body frame), as booleans (...)."""
    x, y, theta = poses[..., 0], poses[..., 1], poses[..., 2]
    c, s = np.cos(theta), np.sin(theta)
    ax, ay = a[..., 0] - x, a[..., 1] - y
    bx, by = b[..., 0] - x, b[..., 1] - y
    p = (c * ax + s * ay, c * ay - s * ax)
    d = (c * bx + s * by - p[0], c * by - s * bx - p[1])
    lo = np.zeros(np.broadcast(x, a[..., 0]).shape)
    hi = np.ones_like(lo)
    crosses = np.ones_like(lo, dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        for k in range(2):
            h = 0.5 * size_m[k]
            parallel = d[k] == 0.0
            crosses &= ~(parallel & (np.abs(p[k]) > h))
            t_a, t_b = (-h - p[k]) / d[k], (h - p[k]) / d[k]
            first, second = np.minimum(t_a, t_b), np.maximum(t_a, t_b)
            lo = np.where(parallel, lo, np.maximum(lo, first))
            hi = np.where(parallel, hi, np.minimum(hi, second))
    return crosses & (lo <= hi)


def reference_first_arrival_s(phi, beta0: float, omega: float, earliest_s):
    """The first time >= ``earliest_s`` at which the stem's direction beta0 + omega t points at phi [s]."""
    period = 2.0 * np.pi / abs(omega)
    t0 = np.mod((np.asarray(phi) - beta0) * np.sign(omega), 2.0 * np.pi) / abs(omega)
    turns = np.maximum(np.ceil((np.asarray(earliest_s) - t0) / period), 0.0)
    return t0 + turns * period


def reference_standoff_candidates(geometry: StandoffGeometry, pose, velocity, hand0, shoulder,
                        match_turn_rad: float, match_end_s: float):
    """The feasible meeting angles of the module docstring, earliest arrival first: an iterator (the
    match's check, the costly one, runs only as far as the caller takes candidates).

    :param pose: the estimated target pose (x, y, theta) at t = 0; ``velocity`` (vx, vy, omega), omega != 0.
    :param hand0: the hand's start (x, y) [m]; ``shoulder`` the first joint's position [m].
    :param match_turn_rad: how far the match turns with the target (``HandleMatch.duration_s`` omega).
    :param match_end_s: how long after T the match's last link check runs (co-rotation, blend, closing) [s].
    """
    g = geometry
    pose = np.asarray(pose, dtype=float)
    velocity = np.asarray(velocity, dtype=float)
    hand0, shoulder = np.asarray(hand0, dtype=float), np.asarray(shoulder, dtype=float)
    omega = float(velocity[2])
    r_s, v = g.standoff_radius_m, g.approach_speed_m_s
    phi = np.arange(int(round(2.0 * np.pi / PHI_GRID_STEP_RAD))) * PHI_GRID_STEP_RAD - np.pi
    u = np.column_stack([np.cos(phi), np.sin(phi)])
    centre0 = pose[:2]
    # the entry: the circle points at t_e the hand's line reaches without entering the keep-out disc
    t_entry = np.maximum(np.hypot(*(centre0 + r_s * u - hand0).T) / v, 0.5)
    centre_e = centre0 + t_entry[:, None] * velocity[:2]
    entry = centre_e + r_s * u
    # (the body's centre moves by at most |v| t_e during the approach: the line keeps that much more)
    visible = reference_segment_distance(hand0, entry, centre_e) >= g.hand_keep_radius_m + \
        float(np.hypot(*velocity[:2])) * t_entry
    # the reach and the last link's proxy (towards the shoulder) along the circle
    link_keep = g.body_half_diagonal_m + LINK_KEEP_M
    toward = shoulder - entry
    link_end = entry + g.last_link_m * toward / np.hypot(*toward.T)[:, None]
    usable = (np.hypot(*toward.T) <= g.reach_m - REACH_MARGIN_M) & \
        (reference_segment_distance(entry, link_end, centre_e) >= link_keep)
    n = phi.size
    steps_turn = int(math.ceil(abs(match_turn_rad) / PHI_GRID_STEP_RAD))
    sign = 1 if omega > 0 else -1
    beta0 = pose[2] + math.atan2(g.handle_offset_m[1], g.handle_offset_m[0])
    out: list[StandoffCandidate] = []
    k_hand = int(np.argmin(np.hypot(*(entry - hand0).T)))
    for m in range(n):
        if not usable[m] or not all(usable[(m + sign * j) % n] for j in range(steps_turn + 1)):
            continue  # the meeting point or the match's arc out of reach / the link through the body
        # the entry: the visible usable point nearest the meeting angle on the arc from the hand's side
        e = None
        side = int(np.sign(reference_wrap_angle(phi[m] - phi[k_hand]))) or 1
        j = m
        for _ in range(n):
            if not usable[j]:
                break
            if visible[j]:
                e = j
                break
            j = (j - side) % n
        if e is None:
            continue
        sweep = float(reference_wrap_angle(phi[m] - phi[e]))
        t_round = r_s * abs(sweep) / v
        ready = t_entry[e] + t_round + HOLD_SETTLE_S
        T = float(reference_first_arrival_s(phi[m], beta0, omega, ready))
        out.append(StandoffCandidate(float(phi[e]), float(phi[e]) + sweep, float(t_entry[e]), t_round, T))
    out.sort(key=lambda c: (c.arrival_s, abs(c.phi_meet - c.phi_entry)))
    return (c for c in out if reference_match_clear(g, pose, velocity, shoulder, c, match_turn_rad, match_end_s))


def reference_match_clear(g: StandoffGeometry, pose, velocity, shoulder, c: StandoffCandidate, turn: float,
                 end_s: float) -> bool:
    """Whether the last link's proxy from the matched hand keeps out of the predicted body (grown by
    ``LINK_KEEP_M``) through the match: the hand from the standoff down the stem to the handle."""
    omega = float(velocity[2])
    tau = abs(turn / omega)
    times = c.arrival_s + np.array([f * tau for f in MATCH_CHECK_FRACTIONS] + [end_s])
    poses = pose + times[:, None] * velocity
    beta = poses[:, 2] + math.atan2(g.handle_offset_m[1], g.handle_offset_m[0])
    handle_r = math.hypot(*g.handle_offset_m)
    radius = np.concatenate([np.linspace(g.standoff_radius_m, handle_r + 0.03, len(MATCH_CHECK_FRACTIONS)),
                             [handle_r + 0.03]])
    hands = poses[:, :2] + radius[:, None] * np.column_stack([np.cos(beta), np.sin(beta)])
    toward = shoulder - hands
    ends = hands + g.last_link_m * toward / np.hypot(*toward.T)[:, None]
    size = tuple(a + 2.0 * LINK_KEEP_M for a in g.body_size_m)
    return not bool(np.any(reference_segments_cross_body(size, poses, hands, ends)))


# ---------------------------------------------------------------- the draws

#: random targets the comparison runs over (the brief's ~200)
N_TARGETS = 200
#: the drawn target's centre and attitude: three_link's nominal centre (handle position less the
#: stem's offset) within this many metres; any attitude at t = 0 (a spinning body's phase is arbitrary)
CENTRE_SPREAD_M = 0.05
#: the spin magnitudes of the v1 law [rad/s] and the drift per axis [m/s]
SPIN_RANGE_RAD_S = (0.03, 1.75)
DRIFT_M_S = 0.002
#: the hand's start within this many metres of the arm's zero state (other starts reach other entries)
HAND_SPREAD_M = 0.1
#: the mission's match for three_link: it turns min(2 |omega|, 1 rad) with the target and its link
#: check runs 0.35 s past the co-rotation (blend, closing, margin), as recorded from its resets
MATCH_TURN_PER_SPIN_S = 2.0
MATCH_TURN_MAX_RAD = 1.0
MATCH_END_AFTER_S = 0.35


def _arm():
    """(geometry, hand's start, shoulder, nominal centre) of three_link's zero state."""
    cfg = load_config("three_link")
    model = FlexibleSpaceRobot(cfg)
    q0, _ = model.zero_state()
    q = rigid_configuration(model, q0[model.base_slice], q0[model.joint_slice])
    centre = np.subtract(cfg.target.handle_position_m, cfg.target.handle_offset_m)
    return StandoffGeometry.of(cfg, model), model.end_effector(q)[:2], model.point_on_link(q, 0, 0.0), centre


@pytest.fixture(scope="module")
def arm():
    return _arm()


def _draws(arm, seed: int = 24):
    geometry, hand0, shoulder, centre = arm
    rng = np.random.default_rng(seed)
    for _ in range(N_TARGETS):
        omega = rng.choice([-1.0, 1.0]) * rng.uniform(*SPIN_RANGE_RAD_S)
        pose = np.array([*(centre + rng.uniform(-CENTRE_SPREAD_M, CENTRE_SPREAD_M, 2)), rng.uniform(-np.pi, np.pi)])
        velocity = np.array([*rng.uniform(-DRIFT_M_S, DRIFT_M_S, 2), omega])
        turn = min(MATCH_TURN_PER_SPIN_S * abs(omega), MATCH_TURN_MAX_RAD)
        yield (geometry, pose, velocity, hand0 + rng.uniform(-HAND_SPREAD_M, HAND_SPREAD_M, 2), shoulder, turn,
               turn / abs(omega) + MATCH_END_AFTER_S)


def _fields(c: StandoffCandidate) -> tuple[float, ...]:
    return (c.phi_entry, c.phi_meet, c.t_entry_s, c.t_round_s, c.arrival_s)


# ---------------------------------------------------------------- the tests

def test_candidates_equal_the_frozen_loop(arm) -> None:
    """Over random targets: the same candidates in the same order with the same floats (bit for bit:
    the same operations in the same order), and the draws reach the loop's branches (the match check
    refusing candidates, targets with no candidate at all, entries off the meeting angle)."""
    refused = empty = rounds = 0
    for args in _draws(arm):
        got = [_fields(c) for c in standoff_candidates(*args)]
        want = [_fields(c) for c in reference_standoff_candidates(*args)]
        assert got == want
        empty += not want
        rounds += sum(c[0] != c[1] for c in want)
        # the candidates before the match check: what the frozen check refused
        refused += sum(not reference_match_clear(args[0], args[1], args[2], args[4], c, args[5], args[6])
                       for c in _unchecked(*args))
    assert refused > 0 and empty > 0 and rounds > 0, (refused, empty, rounds)


def test_a_target_out_of_reach_has_no_candidate(arm) -> None:
    geometry, hand0, shoulder, centre = arm
    far = np.array([centre[0] + geometry.reach_m, centre[1], 0.0])
    args = (geometry, far, np.array([0.0, 0.0, 0.5]), hand0, shoulder, 1.0, 2.35)
    assert list(standoff_candidates(*args)) == [] == list(reference_standoff_candidates(*args))


def _unchecked(geometry, pose, velocity, hand0, shoulder, turn, end_s) -> list[StandoffCandidate]:
    """The reference's candidates before its match check (its check replaced by one that passes all)."""
    saved = globals()["reference_match_clear"]
    globals()["reference_match_clear"] = lambda *args: True
    try:
        return list(reference_standoff_candidates(geometry, pose, velocity, hand0, shoulder, turn, end_s))
    finally:
        globals()["reference_match_clear"] = saved


def test_the_match_check_equals_the_frozen_one(arm) -> None:
    """``_match_clear`` on every unchecked candidate (refused ones too) and on random arrivals."""
    rng = np.random.default_rng(5)
    outcomes = set()
    for g, pose, velocity, hand0, shoulder, turn, end_s in _draws(arm):
        cands = _unchecked(g, pose, velocity, hand0, shoulder, turn, end_s)
        cands += [StandoffCandidate(0.0, 0.0, 1.0, 0.0, t) for t in rng.uniform(0.0, 30.0, 4)]
        for c in cands:
            want = reference_match_clear(g, pose, velocity, shoulder, c, turn, end_s)
            assert standoff._match_clear(g, pose, velocity, shoulder, c, turn, end_s) == want
            outcomes.add(want)
    assert outcomes == {True, False}


def test_the_geometry_helpers_equal_the_frozen_ones() -> None:
    """Segment distances, the slab test (parallel segments, inside and out, included) and the first
    arrival, on random arrays: bit for bit."""
    rng = np.random.default_rng(11)
    a, b, p = (rng.uniform(-1.0, 1.0, (500, 2)) for _ in range(3))
    b[:50] = a[:50]  # zero-length segments: the distance to a point
    assert np.array_equal(standoff._segment_distance(a, b, p), reference_segment_distance(a, b, p))
    poses = np.column_stack([rng.uniform(-0.3, 0.3, (500, 2)), rng.uniform(-np.pi, np.pi, 500)])
    poses[:100, 2] = 0.0
    b[100:200, 1] = a[100:200, 1]  # parallel to the body's x slab at attitude 0
    b[200:250, 0] = a[200:250, 0]
    size = (0.5, 0.4)
    got = standoff.segments_cross_body(size, poses, a, b)
    want = reference_segments_cross_body(size, poses, a, b)
    assert np.array_equal(got, want) and 0 < np.sum(want) < want.size
    phi = rng.uniform(-np.pi, np.pi, 200)
    for omega in (-1.3, -0.05, 0.04, 1.7):
        earliest = rng.uniform(0.0, 40.0, 200)
        assert np.array_equal(standoff.first_arrival_s(phi, 0.3, omega, earliest),
                              reference_first_arrival_s(phi, 0.3, omega, earliest))


#: timed repeats per target of each form (the timing below is a benchmark run by hand, not a test:
#: a wall-time ratio that a loaded machine moves - 1.9x once under a sweep, 3.1x - 4.2x otherwise)
TIMING_REPEATS = 5


def _median_s(fn, draws) -> float:
    import time

    times = []
    for args in draws:
        for _ in range(TIMING_REPEATS):
            start = time.perf_counter()
            fn(*args)
            times.append(time.perf_counter() - start)
    return float(np.median(times))


def _first(fn):
    """The caller's first take (the mission takes one candidate, or a few where the IK refuses)."""
    return lambda *args: next(iter(fn(*args)), None)


def _all(fn):
    return lambda *args: list(fn(*args))


if __name__ == "__main__":  # the timing, both forms in one run: PYTHONPATH=. python tests/test_standoff_speed.py
    draws = list(_draws(_arm()))
    for label, take in (("first", _first), ("all", _all)):
        for _ in range(2):
            new = _median_s(take(standoff_candidates), draws)
            old = _median_s(take(reference_standoff_candidates), draws)
            print(f"{label} candidate(s): array form {1e3 * new:.3f} ms, frozen loop {1e3 * old:.3f} ms median "
                  f"({old / new:.1f}x)")
