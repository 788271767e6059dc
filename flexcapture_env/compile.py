"""Compile and cache the numba kernels ahead of the first run: ``python -m flexcapture_env.compile``.

The hot paths (equations of motion, momentum maps, inverse-kinematics step, contact substeps,
controllers, reward terms) are ``@njit(cache=True)`` functions in the modules of
``KERNEL_MODULES``. numba compiles each on its first call, about a minute in all on a 2-core
machine, and stores the machine code next to the module (``__pycache__``, or under
``NUMBA_CACHE_DIR``); later processes load it in well under a second. Without a notice the first
``flexcapture baseline`` is silent for that minute, so:

* :func:`cold_kernels` tells, without compiling anything, which kernels have no valid cache
  entry for their current source (missing, or written for an older version of the file);
* :func:`warm_up` compiles them by running the code paths of the main jobs once, cheaply (a
  capture mission at the env's 5 ms step, a few env and vector-env steps, a short
  ``simulate``), reporting each stage;
* :func:`ensure_compiled` does both, and says so only when there is something to compile
  (the ``flexcapture`` commands call it before their work).

``cold_kernels`` reads numba's cache index through its ``Dispatcher._cache`` object (numba
0.58-0.68); if numba's internals differ it treats every kernel as cold, so the notice shows
once too often rather than never.

Stale caches: numba keys each cache entry on the source file of the function itself, so a
kernel that calls a kernel of another module (the batched core calls the world, contact,
integrator, law and model kernels) keeps running the old callee's machine code after that
module changes - measured: the core kept a replaced integrator and differed from the readable
path by 3e-9. :func:`invalidate_stale_caches` keeps a digest of every kernel module and of the
modules whose constants they compile in (``DEPENDENCY_MODULES``) beside the cache files and
deletes the cache of every kernel module when it changes; ``kernels()`` runs it first, and so
do ``BatchedCapture`` and the ``flexcapture`` commands.
"""
from __future__ import annotations

import argparse
import hashlib
import importlib
import importlib.util
import sys
import time
from collections.abc import Callable
from pathlib import Path

#: the modules with ``@njit(cache=True)`` kernels (``tests/test_compile.py`` checks the list)
KERNEL_MODULES = (
    "flexcapture_env.model._linalg",
    "flexcapture_env.model._kernel",
    "flexcapture_env.model._momentum_kernel",
    "flexcapture_env.planning._ik_kernel",
    "flexcapture_env.planning._reference_kernel",
    "flexcapture_env.sim._midpoint_kernel",
    "flexcapture_env.sim._contact_kernel",
    "flexcapture_env.sim._world_kernel",
    "flexcapture_env.control._kernel",
    "flexcapture_env.control._laws_kernel",
    "flexcapture_env.envs._core_kernel",
    "flexcapture_env.envs._observation_kernel",
    "flexcapture_env.envs.rewards",
)
#: modules whose module-level constants the kernels compile in (offsets, tolerances, quadrature)
DEPENDENCY_MODULES = (
    "flexcapture_env.model.parameters",
    "flexcapture_env.model.beam",
    "flexcapture_env.sim.stepper",
    "flexcapture_env.planning.handle_matching",
)
#: the digest file written beside the cache entries of the kernel modules
STAMP_NAME = "flexcapture_kernels.sha256"
#: the notice printed before compiling (a 2-core machine: ~1 min idle, 7 min shared by several jobs)
NOTICE = "compiling the physics kernels with numba (first run only: one to a few minutes; cached afterwards)"
#: kernels the warm-up leaves alone: they compile on first use, if ever
NOT_IN_WARM_UP: dict[str, str] = {}
#: modules whose kernels have no Python caller: they are compiled into the batched core
#: (``envs._core_kernel``), whose own cache entry says whether they need compiling. numba writes a
#: callee's own cache entry only when it compiles the callee itself, so after a source change one
#: could stay absent while the core's is valid - and every CLI run announced a compile that never came.
INNER_MODULES = ("flexcapture_env.sim._world_kernel",)
#: physics step of the warm-up mission [s]: the env's step, 5x fewer steps than the config's 1 ms
WARM_UP_PHYSICS_DT_S = 0.005


def _source(name: str) -> Path:
    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None:
        raise ImportError(f"cannot find the source of {name}")
    return Path(spec.origin)


def source_digest() -> str:
    """sha256 of the kernel modules' and ``DEPENDENCY_MODULES``' sources, in order."""
    h = hashlib.sha256()
    for name in (*KERNEL_MODULES, *DEPENDENCY_MODULES):
        h.update(name.encode())
        h.update(_source(name).read_bytes())
    return h.hexdigest()


_checked = False


def invalidate_stale_caches() -> int:
    """Delete the cache entries of every kernel module if any kernel or dependency source changed
    since they were written (module docstring); once per process. Returns the files removed."""
    global _checked
    if _checked:
        return 0
    _checked = True
    from numba.core.dispatcher import Dispatcher

    digest = source_digest()
    folders: dict[Path, set[str]] = {}
    for name in KERNEL_MODULES:
        module = importlib.import_module(name)
        for obj in vars(module).values():
            if isinstance(obj, Dispatcher) and getattr(obj, "__module__", name) == name:
                try:
                    folder = Path(obj._cache._cache_path)
                except AttributeError:  # numba internals changed: nothing to guard
                    return 0
                folders.setdefault(folder, set()).add(_source(name).stem)
                break
    removed = 0
    for folder, stems in folders.items():
        stamp = folder / STAMP_NAME
        if stamp.is_file() and stamp.read_text().strip() == digest:
            continue
        if folder.is_dir():
            for stem in stems:
                for pattern in (f"{stem}.*.nbi", f"{stem}.*.nbc"):
                    for f in folder.glob(pattern):
                        f.unlink(missing_ok=True)
                        removed += 1
        try:
            folder.mkdir(parents=True, exist_ok=True)
            stamp.write_text(digest + "\n")
        except OSError:  # a read-only cache location: numba falls back to its own
            pass
    return removed


def kernels() -> dict:
    """``{"module.function": dispatcher}`` of every cached numba kernel of ``KERNEL_MODULES``
    (stale caches removed first: :func:`invalidate_stale_caches`)."""
    from numba.core.dispatcher import Dispatcher

    invalidate_stale_caches()
    found = {}
    for name in KERNEL_MODULES:
        module = importlib.import_module(name)
        for attr, obj in vars(module).items():
            if isinstance(obj, Dispatcher) and getattr(obj, "__module__", name) == name:
                found[f"{name}.{attr}"] = obj
    return found


def _has_valid_cache(dispatcher) -> bool:
    try:
        return bool(dispatcher._cache._cache_file._load_index())
    except Exception:  # noqa: BLE001 - numba internals changed or the index is unreadable: say cold
        return False


def cold_kernels() -> list[str]:
    """Names of the kernels numba would compile (no cache entry for their current source)."""
    return [name for name, d in kernels().items()
            if name not in NOT_IN_WARM_UP and name.rsplit(".", 1)[0] not in INNER_MODULES
            and not d.signatures and not _has_valid_cache(d)]


def _stage_mission() -> None:
    from flexcapture_env.config import load_config
    from flexcapture_env.mission import CaptureMission

    cfg = load_config("three_link", overrides={"simulation": {"dt_s": WARM_UP_PHYSICS_DT_S}})
    from flexcapture_env.control.rigid_equivalent import RigidEquivalent

    mission = CaptureMission(cfg)
    result = mission.run()  # plan (IK), tracking, impact (contact), grasp, stabilise
    if not result.success:
        raise RuntimeError(f"the warm-up mission failed ({result.failure}); run the tests (pytest)")
    RigidEquivalent(mission.plant).outputs(*mission.plant.zero_state())  # the rigid_equivalent options


def _stage_env() -> None:
    import gymnasium as gym
    import numpy as np

    from flexcapture_env.envs.vector_env import FlexCaptureVectorEnv

    env = gym.make("flexcapture_env:FlexCapture-v0")
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    env.close()
    from flexcapture_env.envs._core_kernel import PARALLEL_MIN_ROBOTS

    for n in (2, PARALLEL_MIN_ROBOTS):  # the serial and the parallel core step
        venv = FlexCaptureVectorEnv(num_envs=n)
        venv.reset(seed=0)
        venv.step(np.zeros(venv.action_space.shape, dtype=np.float32))
        venv.close()


def _stage_simulate() -> None:
    import numpy as np

    from flexcapture_env.config import load_config
    from flexcapture_env.model import FlexibleSpaceRobot
    from flexcapture_env.sim import simulate

    robot = FlexibleSpaceRobot(load_config("paper_2link"))
    q0, qd0 = robot.zero_state()
    tau = np.full(robot.n_joints, 1e-3)
    simulate(robot, q0, qd0, 0.01, 0.001, torque=lambda t, q, qd: tau)


#: (what it compiles, the stage)
STAGES: tuple[tuple[str, Callable[[], None]], ...] = (
    ("model, planner, controllers, contact: a capture mission", _stage_mission),
    ("env: FlexCapture-v0 (the batched compiled core) and the vector env", _stage_env),
    ("simulate(): a free-floating manoeuvre", _stage_simulate),
)


def warm_up(report: Callable[[str], None] | None = None) -> float:
    """Run every stage of ``STAGES`` (compiling what is not cached); ``report`` gets one line per
    stage. Returns the wall time [s]."""
    start = time.perf_counter()
    for k, (what, stage) in enumerate(STAGES, 1):
        t0 = time.perf_counter()
        stage()
        if report is not None:
            report(f"  [{k}/{len(STAGES)}] {what}: {time.perf_counter() - t0:.1f} s")
    return time.perf_counter() - start


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def ensure_compiled(report: Callable[[str], None] = _stderr, prefix: str = "flexcapture") -> bool:
    """If any kernel is cold, say so (``NOTICE``), compile them all with a line per stage and
    return True; else do nothing and return False."""
    cold = cold_kernels()
    if not cold:
        return False
    report(f"{prefix}: {NOTICE} ...")
    wall = warm_up(report)
    report(f"{prefix}: compiled in {wall:.0f} s")
    return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m flexcapture_env.compile", description=__doc__.split("\n")[0])
    parser.add_argument("--check", action="store_true", help="only list the kernels not compiled yet (exit 1 if any)")
    args = parser.parse_args(argv)
    cold = cold_kernels()
    if args.check:
        for name in cold:
            print(name)
        print(f"{len(cold)} of {len(kernels())} kernels not compiled yet" if cold
              else "every kernel is compiled and cached")
        return 1 if cold else 0
    if not cold:
        print(f"every kernel ({len(kernels())}) is compiled and cached; nothing to do")
        return 0
    print(f"{len(cold)} of {len(kernels())} kernels to compile: {NOTICE}", flush=True)
    wall = warm_up(lambda line: print(line, flush=True))
    left = cold_kernels()
    print(f"done in {wall:.0f} s" + (f"; still not cached: {', '.join(left)}" if left else "; cached for later runs"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
