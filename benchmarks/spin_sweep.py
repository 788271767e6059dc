"""The computed-torque baseline against a spinning, drifting target: the curve over spin rate, and
the tumbling task's own episodes.

Sweep: for each spin rate, ``--episodes`` seeded episodes of ``--env`` (default
``FlexCaptureTumbling-v0``; zero residual, the id's randomisation of handle position, target
mass, model error and drift) with the target's spin magnitude fixed by the reset options, its
sign alternating over the seeds (even seeds +, odd seeds -); ``--velocity VX,VY`` fixes the drift
too. Writes ``<out>/spin_sweep.csv`` (one row per spin rate: success rate, endings, median / max
peak impact force, median max base attitude deviation, median residual vibration, median max tip
deflection) and ``<out>/spin_sweep.png`` (those against the spin rate), and prints the table.

By sign (``--by-sign``): each spin sign on its own, ``--episodes`` seeds (0..N-1) for EACH sign
(the same seeds, so the two signs meet the same handles, masses, model errors and drifts). The CSV
then has three rows per rate: ``sign`` ``+``, ``-`` and ``both`` (the 2N episodes pooled), each
with its successes, the Wilson 95 % interval of the success rate (``scipy.stats.binomtest``) and
the medians; the ``both`` row adds the sign comparison: the difference of the success rates
(+ minus -) with Newcombe's hybrid-score 95 % interval, Fisher's exact two-sided p-value (two
independent proportions) and McNemar's exact p-value (the seeds paired). ``<out>/
spin_sweep_episodes.csv`` keeps every episode (seed, sign, ending, metrics), and
``<out>/spin_sweep_table.txt`` the printed table. The figure draws each sign with its interval.

Every sweep records ``max_base_attitude_before_grasp_rad``: the env's info key of that name if it
has one, else computed here from the base attitude sampled after every ``step()`` (the largest
|theta_0(t) - theta_0(0)| at t < ``capture_time_s``; the whole episode where no grasp happened,
where it equals the env's whole-episode ``max_base_attitude_dev_rad``). ``--n-jobs J`` runs the
episodes in J worker processes, one numba (and torch) thread each; the results do not depend on J.

Task (``--task-episodes N``): the id's own episodes, seeds 0..N-1, as drawn (spin magnitude
uniform over the id's range): ``<out>/task_episodes.csv`` (one row per episode) and the summary
``<out>/task.json``: the success rate over all, in the lowest and the top tenth of the spin range,
the medians of the metrics, and the median max tip deflection of the top tenth against that of
the static task (``FlexCapture-v0``'s episodes of the same seeds).

Docs (``--docs``): the same figure as ``docs/figures/spin_sweep.png`` and the README / docs tables
as markdown, ``docs/snippets/spin_sweep_table.md`` (the sweep) and, with ``--task-episodes``,
``docs/snippets/spin_sweep_task.md`` (the task's summary), every number from this run.
``--replot`` rewrites the figure (and with ``--docs`` the snippets) from ``<out>``'s CSV and
``task.json`` without running an episode.

Episodes the baseline gives up on before they start (``CaptureMission``: no intercept within
reach) count as failures ``gave_up`` in the sweep, with no metrics: the medians are over the episodes that
flew (a gave-up episode once counted as a zero force, attitude and deflection, which pulled the
medians down where many gave up). The env itself redraws such a target, so the task's episodes are
all planned ones.

Run: ``python benchmarks/spin_sweep.py --task-episodes 100 --docs`` (0 .. 100 deg/s, 40 seeds each,
~6 min here); ``--env FlexCapture-v0 --spins-deg-s 0 0.5 1 2 --episodes 20 --velocity 0.001,0``;
issue 24's per-sign curve: ``python benchmarks/spin_sweep.py --by-sign --episodes 40 --spins-deg-s
$(seq 0 5 100) --n-jobs 2 --out outputs/spin_sweep_by_sign``.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # measure this checkout

import gymnasium as gym  # noqa: E402
from scipy import stats  # noqa: E402

from agents.baseline_cmd import parse_velocity  # noqa: E402
from flexcapture_env.registration import register_envs  # noqa: E402

DEFAULT_ENV = "FlexCaptureTumbling-v0"
#: the static task the tip deflection is compared with
STATIC_ENV = "FlexCapture-v0"
DEFAULT_SPINS_DEG_S = (0.0, 5.0, 10.0, 15.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0)
#: an episode the baseline refuses to start (no intercept within reach)
GAVE_UP = "gave_up"
#: the task summary's bands: the lowest and the top tenth of the spin range
TENTH = 0.1
#: the largest base attitude deviation before the grasp [rad] (the env's info key if it has one, else computed here)
BEFORE_GRASP = "max_base_attitude_before_grasp_rad"
METRICS = ("peak_impact_force_N", "max_base_attitude_dev_rad", "residual_vibration_J", "max_tip_deflection_m",
           BEFORE_GRASP)
#: the end-of-episode info a sweep keeps (what crosses from a worker process)
_KEPT = ("failure", "is_success", "capture_time_s", *METRICS)
#: ``--by-sign``: the signs' labels in the CSV (their spin's sign) and the row of both pooled
SIGNS = {"+": 1.0, "-": -1.0}
BOTH = "both"
#: the seeds' sign alternation without ``--by-sign`` (even seeds +, odd seeds -)
ALTERNATING = "alternating"
#: the confidence of every interval (Wilson per rate, Newcombe for the difference)
CONFIDENCE = 0.95
#: the task summary's spin bands [deg/s] (the last one ends at the id's range) and the "fast" spins
BAND_EDGES_DEG_S = (0.0, 10.0, 20.0, 40.0, 60.0, 80.0, 100.0)
FAST_SPIN_DEG_S = 60.0
#: ``--docs``: where the figure and the markdown snippets go (the README and docs pages show them)
REPO = Path(__file__).resolve().parents[1]
DOCS_FIGURE = REPO / "docs" / "figures" / "spin_sweep.png"
DOCS_TABLE = REPO / "docs" / "snippets" / "spin_sweep_table.md"
DOCS_TASK = REPO / "docs" / "snippets" / "spin_sweep_task.md"
#: the sweep CSV's columns that are not numbers
_TEXT_COLUMNS = ("env", "velocity_m_s", "endings", "sign")
#: the sweep CSV's integer columns
_INT_COLUMNS = ("episodes", "successes")


def attitude_before_grasp(t_s: np.ndarray, theta_rad: np.ndarray, capture_time_s: float) -> float:
    """The largest base attitude deviation |theta_0(t) - theta_0(t[0])| [rad] over the samples at
    t < ``capture_time_s`` [s] (all of them where no grasp happened: ``capture_time_s`` NaN)."""
    t_s, theta_rad = np.asarray(t_s, dtype=float), np.asarray(theta_rad, dtype=float)
    before = t_s < capture_time_s if np.isfinite(capture_time_s) else np.ones(t_s.shape, dtype=bool)
    return float(np.max(np.abs(theta_rad[before] - theta_rad[0]))) if before.any() else 0.0


def run_episode(env, seed: int, options: dict | None = None) -> dict:
    """One zero-residual episode (``options`` fix the reset); the env's end-of-episode info plus
    the largest transverse tip deflection of any link over the episode [m] and, where the env's
    info has no ``max_base_attitude_before_grasp_rad``, that computed from the base attitude after
    every step (:func:`attitude_before_grasp`; ``before_grasp_computed`` says which)."""
    try:
        env.reset(seed=seed, options=options)
    except ValueError as err:  # the baseline gives up before it starts: no intercept within reach
        # no episode ran: no metric (NaN), so the medians are over the episodes that flew
        return {"failure": GAVE_UP, "is_success": False, "capture_time_s": float("nan"),
                **{k: float("nan") for k in METRICS}, "detail": str(err)}
    u = env.unwrapped
    plant = u.mission.plant
    tips = [plant.tip_indices(k)[1] for k in range(plant.params.n_links)]  # transverse tip coordinates
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    max_tip = 0.0
    t_s, theta_rad = [0.0], [float(u.mission.world.q[2])]  # the planar base attitude theta_0 [rad]
    while True:
        _, _, terminated, truncated, info = env.step(zero)
        q = u.mission.world.q  # synced from the core
        max_tip = max(max_tip, float(np.max(np.abs(q[tips]))))
        t_s.append(float(info["t"]))
        theta_rad.append(float(q[2]))
        if terminated or truncated:
            computed = BEFORE_GRASP not in info
            before = attitude_before_grasp(t_s, theta_rad, info["capture_time_s"]) if computed else info[BEFORE_GRASP]
            return {**info, "max_tip_deflection_m": max_tip, BEFORE_GRASP: float(before),
                    "before_grasp_computed": computed}


def fixed_spin_episode(env, seed: int, spin_rad_s: float, velocity_m_s) -> dict:
    """The seed's randomised episode with the target's spin (and, if given, drift) fixed."""
    env.reset(seed=seed)
    options = {**env.unwrapped.episode_parameters.as_dict(), "target_spin_rate_rad_s": spin_rad_s}
    if velocity_m_s is not None:
        options["target_velocity_m_s"] = velocity_m_s
    return run_episode(env, seed, options)


def write_csv(path: Path, rows: list[dict]) -> None:
    """``rows`` (dicts with the same keys) as a CSV file with a header, its folder made if need be."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def read_csv(path: Path) -> list[dict]:
    """A CSV written by :func:`write_csv` back as dicts, numbers as numbers (``--replot``)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        for k, v in row.items():
            if k not in _TEXT_COLUMNS:
                row[k] = int(v) if k in _INT_COLUMNS else float(v)
    return rows


def _medians(infos: list[dict]) -> dict:
    return {f"{k}_median": float(np.nanmedian([i[k] for i in infos])) if any(np.isfinite(i[k]) for i in infos)
            else float("nan") for k in METRICS}


# ------------------------------------------------------------------------------ statistics
def wilson_interval(successes: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The Wilson score interval of a binomial success rate (``scipy.stats.binomtest``)."""
    ci = stats.binomtest(successes, n).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def difference_interval(k1: int, n1: int, k2: int, n2: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Newcombe's hybrid-score interval (his method 10, Stat. Med. 17, 873 (1998)) of p1 - p2 from
    the two Wilson intervals: defined at 0 and at n successes, where the Wald interval collapses."""
    p1, p2 = k1 / n1, k2 / n2
    l1, u1 = wilson_interval(k1, n1, confidence)
    l2, u2 = wilson_interval(k2, n2, confidence)
    d = p1 - p2
    return float(d - np.hypot(p1 - l1, u2 - p2)), float(d + np.hypot(u1 - p1, p2 - l2))


def sign_comparison(plus: list[bool], minus: list[bool]) -> dict:
    """The two signs' success at one rate (lists of per-seed success, the same seeds in the same
    order): the difference + minus - with its interval, Fisher's exact two-sided p-value (two
    independent proportions) and McNemar's exact p-value (the seeds paired: a binomial test of the
    discordant seeds against 1/2)."""
    n1, n2, k1, k2 = len(plus), len(minus), int(sum(plus)), int(sum(minus))
    low, high = difference_interval(k1, n1, k2, n2)
    fisher = stats.fisher_exact([[k1, n1 - k1], [k2, n2 - k2]]).pvalue
    only_plus = sum(a and not b for a, b in zip(plus, minus))
    only_minus = sum(b and not a for a, b in zip(plus, minus))
    discordant = only_plus + only_minus
    mcnemar = stats.binomtest(only_plus, discordant, 0.5).pvalue if discordant else 1.0
    return {"success_diff": k1 / n1 - k2 / n2, "success_diff_ci95_low": low, "success_diff_ci95_high": high,
            "fisher_p": float(fisher), "mcnemar_p": float(mcnemar)}


_NO_COMPARISON = dict.fromkeys(("success_diff", "success_diff_ci95_low", "success_diff_ci95_high", "fisher_p",
                                "mcnemar_p"), float("nan"))


# ------------------------------------------------------------------------------ the sweep
def episode_plan(episodes: int, by_sign: bool) -> list[tuple[int, str]]:
    """(seed, sign label) of every episode at one rate: seeds 0..N-1 alternating (even +, odd -),
    or with ``by_sign`` seeds 0..N-1 with + and then the same seeds with -."""
    if by_sign:
        return [(s, sign) for sign in SIGNS for s in range(episodes)]
    return [(s, "+" if s % 2 == 0 else "-") for s in range(episodes)]


_WORKER_ENVS: dict = {}


def _one_thread() -> None:
    """A worker process's initializer: one numba (and, if loaded, torch) thread, the cores being
    the pool's."""
    import numba

    numba.set_num_threads(1)
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def _sweep_job(job: tuple) -> dict:
    """One fixed-spin episode (env id, seed, spin [rad/s], drift or None): the kept info."""
    env_id, seed, spin_rad_s, velocity_m_s = job
    if env_id not in _WORKER_ENVS:
        register_envs()
        _WORKER_ENVS[env_id] = gym.make(f"flexcapture_env:{env_id}")
    info = fixed_spin_episode(_WORKER_ENVS[env_id], seed, spin_rad_s, velocity_m_s)
    return {k: info.get(k) for k in (*_KEPT, "before_grasp_computed")}


def summarise(infos: list[dict], common: dict, sign: str) -> dict:
    """One CSV row: the episodes ``infos`` at one rate (``common``: env, drift, rate) of ``sign``."""
    n = len(infos)
    successes = int(sum(bool(i["is_success"]) for i in infos))
    low, high = wilson_interval(successes, n)
    endings = Counter(i["failure"] or "success" for i in infos)
    peaks = np.array([i["peak_impact_force_N"] for i in infos])
    return {**common, "sign": sign, "episodes": n, "successes": successes, "success_rate": successes / n,
            "success_ci95_low": low, "success_ci95_high": high,
            "endings": ";".join(f"{k}:{v}" for k, v in sorted(endings.items())),
            "peak_impact_force_max_N": float(np.nanmax(peaks)) if np.isfinite(peaks).any() else float("nan"),
            **_medians(infos), **_NO_COMPARISON}


def rate_rows(infos: list[dict], plan: list[tuple[int, str]], common: dict, by_sign: bool) -> list[dict]:
    """The CSV rows of one rate: one (signs alternating), or +, - and both with the comparison."""
    if not by_sign:
        return [summarise(infos, common, ALTERNATING)]
    per_sign = {sign: [i for i, (_, s) in zip(infos, plan) if s == sign] for sign in SIGNS}
    both = summarise(infos, common, BOTH)
    both.update(sign_comparison(*([bool(i["is_success"]) for i in per_sign[sign]] for sign in SIGNS)))
    return [summarise(per_sign[sign], common, sign) for sign in SIGNS] + [both]


def _progress(rows: list[dict]) -> str:
    parts = []
    for r in rows:
        parts.append(f"[{r['sign']}] success {100 * r['success_rate']:5.1f} % ({r['endings']}), attitude median "
                     f"{1e3 * r['max_base_attitude_dev_rad_median']:.1f} mrad (before grasp "
                     f"{1e3 * r[BEFORE_GRASP + '_median']:.1f})")
    return f"  {rows[0]['spin_deg_s']:5.2f} deg/s: " + "; ".join(parts)


def sweep(env_id: str, spins_deg_s, episodes: int, velocity_m_s, out: Path, by_sign: bool = False,
          n_jobs: int = 1) -> list[dict]:
    """The sweep's rows (module docstring), written to ``<out>/spin_sweep.csv`` with every episode
    in ``<out>/spin_sweep_episodes.csv``; ``n_jobs`` worker processes (1: this one)."""
    plan = episode_plan(episodes, by_sign)
    jobs = [(env_id, seed, SIGNS[sign] * float(np.deg2rad(deg)), velocity_m_s)
            for deg in spins_deg_s for seed, sign in plan]
    pool = ProcessPoolExecutor(n_jobs, initializer=_one_thread) if n_jobs > 1 else None
    results = pool.map(_sweep_job, jobs, chunksize=1) if pool else map(_sweep_job, jobs)
    rows, episode_rows, computed = [], [], set()
    try:
        for deg in spins_deg_s:
            infos = [next(results) for _ in plan]
            computed.update(i["before_grasp_computed"] for i in infos if i["failure"] != GAVE_UP)
            common = {"env": env_id, "velocity_m_s": _velocity_text(velocity_m_s), "spin_deg_s": deg,
                      "spin_rad_s": float(np.deg2rad(deg))}
            rows += rate_rows(infos, plan, common, by_sign)
            episode_rows += [{"spin_deg_s": deg, "seed": seed, "sign": sign, "success": bool(i["is_success"]),
                              "failure": i["failure"] or "", "capture_time_s": i["capture_time_s"],
                              **{k: i[k] for k in METRICS}} for i, (seed, sign) in zip(infos, plan)]
            print(_progress(rows[-(3 if by_sign else 1):]), flush=True)
            write_csv(out / "spin_sweep.partial.csv", rows)  # the rates so far, should the run stop
    finally:
        if pool:
            pool.shutdown()
    if True in computed:
        print(f"  ({BEFORE_GRASP}: not in {env_id}'s info; computed here from the base attitude after every step)")
    if not by_sign:  # the sign and the signs' comparison belong to --by-sign
        for r in rows:
            for k in ("sign", *_NO_COMPARISON):
                r.pop(k)
    write_csv(out / "spin_sweep.csv", rows)
    write_csv(out / "spin_sweep_episodes.csv", episode_rows)
    (out / "spin_sweep.partial.csv").unlink()
    return rows


def _velocity_text(velocity_m_s) -> str:
    """The fixed drift as the CSV keeps it ("" for the id's own draw)."""
    return "" if velocity_m_s is None else f"{velocity_m_s[0]:g},{velocity_m_s[1]:g}"


def _drift_words(row: dict) -> str:
    v = row["velocity_m_s"]
    return "the id's drift" if not v else "drift ({}, {}) m/s".format(*v.split(","))


def _endings(row: dict) -> Counter:
    """A sweep row's endings ("collision:5;success:35") as counts."""
    return Counter({k: int(n) for k, n in (e.split(":") for e in row["endings"].split(";") if e)})


def task(env_id: str, episodes: int, out: Path, static_tip_m: float | None) -> dict:
    """The id's own seeded episodes and their summary (module docstring)."""
    env = gym.make(f"flexcapture_env:{env_id}")
    lo, hi = env.unwrapped.options.ranges().target_spin_rate_range_rad_s
    rows = []
    for seed in range(episodes):
        info = run_episode(env, seed)
        p = info["episode_parameters"]
        vx, vy = p["target_velocity_m_s"]
        rows.append({"seed": seed, "spin_rad_s": p["target_spin_rate_rad_s"], "velocity_x_m_s": vx,
                     "velocity_y_m_s": vy,
                     "success": bool(info["is_success"]),
                     "failure": info["failure"] or "", **{k: info[k] for k in METRICS}})
    env.close()
    write_csv(out / "task_episodes.csv", rows)
    spin = np.abs([r["spin_rad_s"] for r in rows])
    band = TENTH * (hi - lo)

    def summary(sel) -> dict:
        chosen = [r for r, keep in zip(rows, sel) if keep]
        if not chosen:
            return {"episodes": 0}
        return {"episodes": len(chosen), "success_rate": float(np.mean([r["success"] for r in chosen])),
                "endings": dict(Counter(r["failure"] or "success" for r in chosen)), **_medians(chosen)}

    edges = [e for e in np.deg2rad(BAND_EDGES_DEG_S) if e < hi] + [hi]
    bands = [{"low_deg_s": float(np.rad2deg(a)), "high_deg_s": float(np.rad2deg(b)),
              "episodes": int(np.sum((spin >= a) & ((spin < b) | ((b == edges[-1]) & (spin <= b)))))}
             for a, b in zip(edges[:-1], edges[1:])]
    signed = np.array([r["spin_rad_s"] for r in rows])
    fast = np.deg2rad(FAST_SPIN_DEG_S)
    result = {"env": env_id, "episodes": episodes, "seeds": [0, episodes - 1], "spin_range_rad_s": [lo, hi],
              "all": summary([True] * len(rows)), "lowest_tenth": summary(spin <= lo + band),
              "top_tenth": summary(spin >= hi - band), "spin_bands": bands,
              "fast_spins": {"above_deg_s": FAST_SPIN_DEG_S, "positive": int(np.sum(signed > fast)),
                             "negative": int(np.sum(signed < -fast))}}
    if static_tip_m:
        result["static_max_tip_deflection_m_median"] = static_tip_m
        top = result["top_tenth"].get("max_tip_deflection_m_median")
        result["top_tenth_tip_deflection_over_static"] = top / static_tip_m if top is not None else None
    (out / "task.json").write_text(json.dumps(result, indent=2))
    for name in ("all", "lowest_tenth", "top_tenth"):
        r = result[name]
        if r["episodes"]:
            print(f"  {name:>12}: {r['episodes']:3d} episodes, success {100 * r['success_rate']:5.1f} % "
                  f"{r['endings']}, "
                  f"median peak {r['peak_impact_force_N_median']:.2f} N, attitude "
                  f"{1e3 * r['max_base_attitude_dev_rad_median']:.2f} mrad, vibration "
                  f"{r['residual_vibration_J_median']:.3g} J, tip {1e3 * r['max_tip_deflection_m_median']:.2f} mm")
    if static_tip_m:
        ratio = result["top_tenth_tip_deflection_over_static"]
        print(f"  the top tenth's median max tip deflection over the static task's: {ratio:.1f}" if ratio else
              "  no episode in the top tenth of the spin range")
    return result


def is_by_sign(rows: list[dict]) -> bool:
    """Whether the sweep's rows are ``--by-sign``'s (a row per sign and rate)."""
    return rows[0].get("sign", ALTERNATING) != ALTERNATING


def of_sign(rows: list[dict], sign: str) -> list[dict]:
    return [r for r in rows if r["sign"] == sign]


def plot(rows: list[dict], path: Path) -> None:
    """The sweep's curves against the spin rate, the axis over the swept range."""
    if is_by_sign(rows):
        return plot_by_sign(rows, path)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    spin = np.array([r["spin_deg_s"] for r in rows])
    fig, axes = plt.subplots(1, 4, figsize=(17, 3.9))
    axes[0].plot(spin, [100 * r["success_rate"] for r in rows], "o-")
    axes[0].set_ylabel("capture success [%]")
    axes[0].set_ylim(-5, 105)
    axes[1].plot(spin, [r["peak_impact_force_N_median"] for r in rows], "o-", label="median")
    axes[1].plot(spin, [r["peak_impact_force_max_N"] for r in rows], "s--", label="max")
    axes[1].set_ylabel("peak impact force [N]")
    axes[1].legend()
    axes[2].plot(spin, [1e3 * r["max_tip_deflection_m_median"] for r in rows], "o-")
    axes[2].set_ylabel("max tip deflection, median [mm]")
    vibration = np.array([1e6 * r["residual_vibration_J_median"] for r in rows])
    if np.any(vibration > 0):  # a log axis needs one positive value (no rate captured: left empty)
        axes[3].semilogy(spin, np.where(vibration > 0, vibration, np.nan), "o-")
    axes[3].set_ylabel("residual vibration, median [uJ]\n(captured: strain energy, last second)")
    pad = 0.03 * max(float(np.ptp(spin)), 1.0)
    for ax in axes:
        ax.set_xlabel("target spin rate [deg/s]")
        ax.set_xlim(spin.min() - pad, spin.max() + pad)
        ax.grid(alpha=0.3)
    fig.suptitle(f"computed-torque baseline vs target spin ({rows[0]['env']}, {rows[0]['episodes']} seeds per rate, "
                 f"sign alternating, {_drift_words(rows[0])})")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


#: ``--by-sign``'s figure: each sign's colour and marker
_SIGN_STYLE = {"+": ("tab:blue", "o"), "-": ("tab:red", "s")}


def plot_by_sign(rows: list[dict], path: Path) -> None:
    """``--by-sign``'s curves against the spin rate: success with its Wilson 95 % interval, the
    median max base attitude (whole episode and before the grasp), median peak force and tip
    deflection, each sign on its own."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(18, 4.2))
    for sign, (colour, marker) in _SIGN_STYLE.items():
        sel = of_sign(rows, sign)
        spin = np.array([r["spin_deg_s"] for r in sel])
        rate = np.array([100 * r["success_rate"] for r in sel])
        err = np.array([[100 * (r["success_rate"] - r["success_ci95_low"]) for r in sel],
                        [100 * (r["success_ci95_high"] - r["success_rate"]) for r in sel]])
        axes[0].errorbar(spin, rate, yerr=err, fmt=marker + "-", color=colour, capsize=3, label=f"spin {sign}")
        axes[1].plot(spin, [1e3 * r["max_base_attitude_dev_rad_median"] for r in sel], marker + "-", color=colour,
                     label=f"{sign}, whole episode")
        axes[1].plot(spin, [1e3 * r[BEFORE_GRASP + "_median"] for r in sel], marker + ":", color=colour,
                     mfc="none", label=f"{sign}, before the grasp")
        axes[2].plot(spin, [r["peak_impact_force_N_median"] for r in sel], marker + "-", color=colour,
                     label=f"spin {sign}")
        axes[3].plot(spin, [1e3 * r["max_tip_deflection_m_median"] for r in sel], marker + "-", color=colour,
                     label=f"spin {sign}")
    axes[0].set_ylabel("capture success [%] (Wilson 95 %)")
    axes[0].set_ylim(-5, 105)
    axes[1].set_ylabel("max base attitude deviation, median [mrad]")
    axes[2].set_ylabel("peak impact force, median [N]")
    axes[3].set_ylabel("max tip deflection, median [mm]")
    spin = np.array([r["spin_deg_s"] for r in rows])
    pad = 0.03 * max(float(np.ptp(spin)), 1.0)
    for ax in axes:
        ax.set_xlabel("target spin rate [deg/s]")
        ax.set_xlim(spin.min() - pad, spin.max() + pad)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    n = of_sign(rows, "+")[0]["episodes"]
    fig.suptitle(f"zero-residual baseline vs target spin, each sign ({rows[0]['env']}, seeds 0..{n - 1} per rate "
                 f"and sign, {_drift_words(rows[0])})")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _num(v: float, sig: int | None = None) -> str:
    """A table entry: "-" for none, "0" for an exact zero, else ``sig`` significant figures (default:
    2 below 1, 3 from 1), trailing zeros kept ("31.0", "0.80")."""
    if v is None or not np.isfinite(v):
        return "-"
    if v == 0:
        return "0"
    if abs(v) >= 1000:
        return f"{v:.0f}"
    text = f"{v:#.{sig or (2 if abs(v) < 1 else 3)}g}"
    return text.rstrip(".")


def _count_words(endings: dict, skip=("success",)) -> str:
    """{"collision": 29} as "29 collisions"."""
    words = []
    for name, n in sorted(endings.items()):
        if name not in skip:
            name = name.replace("_", " ")
            words.append(f"{n} {name}{'s' if n != 1 and not name.endswith('up') else ''}")
    return ", ".join(words) or "no failures"


def _percent(rate: float) -> str:
    return f"{100 * rate:.4g}"


def _p(v: float) -> str:
    return "-" if not np.isfinite(v) else ("1" if v >= 0.9995 else f"{v:.2g}" if v >= 0.001 else f"{v:.1e}")


def table_markdown_by_sign(rows: list[dict]) -> str:
    """``--by-sign``'s table (one rate a row): each sign's success with its interval, the signs'
    difference with its interval and p-values, and each sign's median max base attitude (whole
    episode and before the grasp)."""
    def ci(r: dict) -> str:
        return (f"{100 * r['success_rate']:.1f} [{100 * r['success_ci95_low']:.1f}, "
                f"{100 * r['success_ci95_high']:.1f}]")

    plus, minus, both = of_sign(rows, "+"), of_sign(rows, "-"), of_sign(rows, BOTH)
    n = plus[0]["episodes"]
    lines = ["<!-- written by benchmarks/spin_sweep.py --by-sign from its spin_sweep.csv: do not edit by hand -->",
             "| spin [deg/s] | captured + [%] | captured - [%] | + minus - [points] | Fisher p | McNemar p "
             "| attitude + / - / both [mrad] | before grasp + / - / both [mrad] | collisions / gave up + | "
             "collisions / gave up - |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for a, b, c in zip(plus, minus, both):
        ea, eb = _endings(a), _endings(b)
        att = " / ".join(_num(1e3 * r["max_base_attitude_dev_rad_median"]) for r in (a, b, c))
        before = " / ".join(_num(1e3 * r[BEFORE_GRASP + "_median"]) for r in (a, b, c))
        lines.append(f"| {a['spin_deg_s']:g} | {ci(a)} | {ci(b)} | {100 * c['success_diff']:+.1f} "
                     f"[{100 * c['success_diff_ci95_low']:+.1f}, {100 * c['success_diff_ci95_high']:+.1f}] | "
                     f"{_p(c['fisher_p'])} | {_p(c['mcnemar_p'])} | {att} | {before} | "
                     f"{ea['collision']}/{ea[GAVE_UP]} | {eb['collision']}/{eb[GAVE_UP]} |")
    others = Counter()
    for r in plus + minus:
        others.update({k: v for k, v in _endings(r).items() if k not in ("success", "collision", GAVE_UP)})
    other = ("No other endings occurred." if not others else "Other endings: " + _count_words(others, skip=()) + ".")
    drift = "" if not rows[0]["velocity_m_s"] else f", {_drift_words(rows[0])}"
    lines += ["", f"Each rate and sign uses `{rows[0]['env']}`'s seeds 0..{n - 1} with the spin fixed{drift} (the "
              f"same seeds for both signs). Success: Wilson {100 * CONFIDENCE:g} % intervals; the difference: "
              "Newcombe's hybrid-score interval; Fisher: exact test of two independent proportions; McNemar: exact "
              f"test of the seeds paired. {other} The medians are over the episodes that flew (those the baseline "
              "did not give up on); 'before grasp' is the largest base attitude deviation before the grasp (the "
              "whole episode where none happened)."]
    return "\n".join(lines) + "\n"


def table_markdown(rows: list[dict]) -> str:
    """The sweep as the README / docs table (rates across, one metric a row) and its caption."""
    if is_by_sign(rows):
        return table_markdown_by_sign(rows)

    def row(label: str, cells) -> str:
        return f"| {label} | " + " | ".join(cells) + " |"

    endings = [_endings(r) for r in rows]
    n = rows[0]["episodes"]
    lines = ["<!-- written by benchmarks/spin_sweep.py --docs from its spin_sweep.csv: do not edit by hand -->",
             row("spin [deg/s]", (f"{r['spin_deg_s']:g}" for r in rows)),
             "|---|" + "---:|" * len(rows),
             row(f"captured [%] ({n} seeds)", (_percent(r["success_rate"]) for r in rows)),
             row("collisions / gave up", (f"{e['collision']}/{e[GAVE_UP]}" for e in endings)),
             row("peak impact force, median [N]", (_num(r["peak_impact_force_N_median"]) for r in rows)),
             row("max base attitude deviation, median [mrad]",
                 (_num(1e3 * r["max_base_attitude_dev_rad_median"]) for r in rows)),
             *([row("max base attitude before the grasp, median [mrad]",
                    (_num(1e3 * r[BEFORE_GRASP + "_median"]) for r in rows))] if BEFORE_GRASP + "_median" in rows[0]
               else []),
             row("residual vibration (captured), median [uJ]",
                 (_num(1e6 * r["residual_vibration_J_median"]) for r in rows)),
             row("max tip deflection, median [mm]", (_num(1e3 * r["max_tip_deflection_m_median"]) for r in rows))]
    others = Counter()
    for e in endings:
        others.update({k: v for k, v in e.items() if k not in ("success", "collision", GAVE_UP)})
    other = ("No other endings occurred." if not others else
             "Other endings: " + _count_words(others, skip=()) + ".")
    drift = "" if not rows[0]["velocity_m_s"] else f", {_drift_words(rows[0])}"
    lines += ["", f"Each rate uses `{rows[0]['env']}`'s seeds 0..{n - 1} with the spin fixed, sign alternating"
              f"{drift}. {other} The medians are over the episodes that flew (those the baseline did not give "
              "up on)."]
    return "\n".join(lines) + "\n"


def task_markdown(result: dict) -> str:
    """The task's summary (``task.json``) as the README / docs paragraph."""
    a, low, top = result["all"], result["lowest_tenth"], result["top_tenth"]
    lo, hi = np.rad2deg(result["spin_range_rad_s"])
    tenth = TENTH * (hi - lo)
    bands = result["spin_bands"]
    names = [f"{b['low_deg_s']:g}-{b['high_deg_s']:g}" for b in bands]
    uniform = [f"{result['episodes'] * (b['high_deg_s'] - b['low_deg_s']) / (hi - lo):.3g}" for b in bands]

    def listed(items) -> str:
        items = list(items)
        return ", ".join(items[:-1]) + " and " + items[-1] if len(items) > 1 else "".join(items)

    def band_line(name: str, r: dict, a_deg: float, b_deg: float) -> str:
        head = f"{name} ({a_deg:g}-{b_deg:g} deg/s, {r['episodes']} episode{'s' if r['episodes'] != 1 else ''})"
        if not r["episodes"]:
            return head + ": none drawn"
        failures = _count_words(r["endings"])
        return (f"{head}: {_percent(r['success_rate'])} % captured"
                + (f" ({failures})" if failures != "no failures" else ""))

    fast = result["fast_spins"]
    lines = [f"<!-- written by benchmarks/spin_sweep.py --task-episodes {result['episodes']} --docs from its task.json:"
             f" do not edit by hand -->",
             f"`{result['env']}`'s own {result['episodes']} episodes (seeds {result['seeds'][0]}.."
             f"{result['seeds'][1]}, spin as drawn): **{_percent(a['success_rate'])} % captured**"
             + (f" ({_count_words(a['endings'])})." if a["success_rate"] < 1 else "."),
             "",
             f"- Spin magnitudes: {listed(str(b['episodes']) for b in bands)} episodes in "
             f"{listed(names)} deg/s (a uniform draw: {listed(uniform)}; the env draws another target where the "
             f"baseline gives up). "
             f"Above {fast['above_deg_s']:g} deg/s: {fast['negative']} negative, {fast['positive']} positive.",
             f"- Medians: peak impact force {_num(a['peak_impact_force_N_median'], 2)} N, max base attitude deviation "
             f"{_num(1e3 * a['max_base_attitude_dev_rad_median'], 2)} mrad, residual vibration (captured episodes) "
             f"{_num(1e6 * a['residual_vibration_J_median'], 2)} uJ, max tip deflection "
             f"{_num(1e3 * a['max_tip_deflection_m_median'], 2)} mm.",
             "- " + band_line("Lowest tenth of the spin range", low, lo, lo + tenth) + ".",
             "- " + band_line("Top tenth", top, hi - tenth, hi)]
    static = result.get("static_max_tip_deflection_m_median")
    if top["episodes"] and static:
        lines[-1] += (f", with a median max tip deflection of {_num(1e3 * top['max_tip_deflection_m_median'])} mm, "
                      f"{_num(result['top_tenth_tip_deflection_over_static'])}x the static task's "
                      f"{_num(1e3 * static)} mm (`{STATIC_ENV}` on the same seeds)")
    lines[-1] += "."
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default=DEFAULT_ENV, help=f"env id (default {DEFAULT_ENV})")
    parser.add_argument("--spins-deg-s", type=float, nargs="+", default=list(DEFAULT_SPINS_DEG_S))
    parser.add_argument("--episodes", type=int, default=40, help="seeds per spin rate (default 40)")
    parser.add_argument("--velocity", type=parse_velocity, default=None,
                        help="fix the target's drift velocity VX,VY [m/s] (default: the id's draw)")
    parser.add_argument("--by-sign", action="store_true",
                        help="each spin sign on its own: --episodes seeds for EACH sign, intervals and the signs' "
                             "comparison (module docstring)")
    parser.add_argument("--n-jobs", type=int, default=1,
                        help="worker processes for the sweep's episodes, one numba thread each (default 1: this one)")
    parser.add_argument("--task-episodes", type=int, default=0,
                        help="also run the id's own episodes, seeds 0..N-1, and summarise them (task.json)")
    parser.add_argument("--out", type=Path, default=Path("outputs/spin_sweep"))
    parser.add_argument("--docs", action="store_true",
                        help=f"also write the figure to {DOCS_FIGURE.relative_to(REPO)} and the tables to "
                             f"{DOCS_TABLE.relative_to(REPO)} (and, with the task, {DOCS_TASK.relative_to(REPO)})")
    parser.add_argument("--replot", action="store_true",
                        help="run no episode: redraw the figure (and with --docs the snippets) from <out>'s "
                             "spin_sweep.csv and task.json")
    args = parser.parse_args()
    if args.episodes < 1 or args.task_episodes < 0 or args.n_jobs < 1 or any(s < 0 for s in args.spins_deg_s):
        parser.error("--episodes and --n-jobs must be >= 1, --task-episodes >= 0 and the spin rates >= 0 (the sign "
                     "alternates over the seeds, or --by-sign runs each)")
    if args.by_sign and args.docs:
        parser.error("--docs writes the docs' table of the alternating sweep; run --by-sign without --docs (its table "
                     "is in <out>/spin_sweep_table.txt)")
    result = None
    if args.replot:
        rows = read_csv(args.out / "spin_sweep.csv")
        if (args.out / "task.json").exists():
            result = json.loads((args.out / "task.json").read_text())
    else:
        register_envs()
        drift = "the id's drift" if args.velocity is None else f"drift ({args.velocity[0]:g}, {args.velocity[1]:g}) m/s"
        signs = "for each sign" if args.by_sign else "(sign alternating)"
        print(f"{args.env} zero-residual baseline, {args.episodes} seeds per spin rate {signs}, {drift}, "
              f"{args.n_jobs} process(es)")
        start = time.perf_counter()
        rows = sweep(args.env, args.spins_deg_s, args.episodes, args.velocity, args.out, args.by_sign, args.n_jobs)
        print(f"wrote {args.out / 'spin_sweep.csv'} and {args.out / 'spin_sweep_episodes.csv'} "
              f"({time.perf_counter() - start:.0f} s)")
        if args.task_episodes:
            static = gym.make(f"flexcapture_env:{STATIC_ENV}")
            static_tip = float(np.median([run_episode(static, s)["max_tip_deflection_m"]
                                          for s in range(args.task_episodes)]))
            static.close()
            print(f"{STATIC_ENV} (the static task), seeds 0..{args.task_episodes - 1}: median max tip deflection "
                  f"{1e3 * static_tip:.2f} mm")
            print(f"{args.env}: its own episodes, seeds 0..{args.task_episodes - 1}")
            result = task(args.env, args.task_episodes, args.out, static_tip)
            print(f"wrote {args.out / 'task_episodes.csv'} and {args.out / 'task.json'}")
    table = table_markdown(rows)
    print(table)
    (args.out / "spin_sweep_table.txt").write_text(table)
    figures = [args.out / "spin_sweep.png"] + ([DOCS_FIGURE] if args.docs else [])
    for path in figures:
        plot(rows, path)
    print("wrote " + " and ".join(str(p) for p in figures))
    if args.docs:
        DOCS_TABLE.parent.mkdir(parents=True, exist_ok=True)
        DOCS_TABLE.write_text(table)
        written = [DOCS_TABLE]
        if result is not None:
            DOCS_TASK.write_text(task_markdown(result))
            written.append(DOCS_TASK)
        print("wrote " + " and ".join(str(p) for p in written)
              + ("" if result is not None else f" (no task run: {DOCS_TASK} left as it was)"))

if __name__ == "__main__":
    main()
