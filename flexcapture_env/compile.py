"""Compile and cache the numba kernels ahead of the first run: ``python -m flexcapture_env.compile``.

The hot paths (equations of motion, momentum maps, inverse-kinematics step, contact substeps,
controllers, reward terms) are ``@njit(cache=True)`` functions in the modules of
``KERNEL_MODULES``. numba compiles each on its first call and stores the machine code next to
the module (``__pycache__``, or under ``NUMBA_CACHE_DIR``); later processes load it in well under
a second. Compiling is slow - from an empty cache, in CPU seconds of one core: the capture
mission's kernels ~85 s, the env's batched core and what it calls ~260 s, ``simulate``'s ~55 s -
so each command compiles only what it calls, and says so:

* ``STAGES``: the warm-up stages, each a cheap run of one code path (``Stage.run(config)``) and
  the kernels it compiles that the command calls from Python (``Stage.kernels``: its cold check);
* ``COMMAND_STAGES``: the stages of each ``flexcapture`` command - ``baseline`` the mission's plan,
  integrator and contact substeps, not the env's batched core nor its observation kernels;
  ``compile`` all of them;
* :func:`cold_kernels` tells, without compiling anything, which kernels (of a command, or all)
  have no valid cache entry for their current source (missing, or written for an older version of
  the file);
* :func:`warm_up` runs stages and reports a line per stage; the stages marked ``second_process``
  (the integrator and the contact substeps, half of the mission's compile) run in one more
  interpreter beside this one when the machine has two cores (numba compiles in one thread);
* :func:`ensure_compiled` does both for a command, and says so only when there is something to
  compile (the ``flexcapture`` commands call it before their work).

``cold_kernels`` reads numba's cache index through its ``Dispatcher._cache`` object (numba
0.58-0.68); if numba's internals differ it treats every kernel as cold, so the notice shows
once too often rather than never.

The kernel modules' cache itself - which modules hold kernels, stale entries dropped when a
source they depend on changed, the index writes locked between the warm-up's two processes - is
``flexcapture_env.kernel_cache``'s (the bottom of the package, which the env's batched core calls
too); this module, above the env, runs the layers' code paths that compile the kernels.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flexcapture_env.kernel_cache import KERNEL_MODULES as KERNEL_MODULES  # the list, named here in the docs
from flexcapture_env.kernel_cache import _has_valid_cache, kernels, serialise_cache_writes

#: the notice printed before compiling
NOTICE = "compiling the physics kernels with numba (first run only, the kernels this command uses; cached afterwards)"
#: kernels the warm-up leaves alone: they compile on first use, if ever
NOT_IN_WARM_UP: dict[str, str] = {}
#: modules whose kernels have no Python caller: they are compiled into the batched core
#: (``envs._core_kernel``), whose own cache entry says whether they need compiling. numba writes a
#: callee's own cache entry only when it compiles the callee itself, so after a source change one
#: could stay absent while the core's is valid - and every CLI run announced a compile that never came.
INNER_MODULES = ("flexcapture_env.sim._world_kernel", "flexcapture_env.control._wheel_kernel")


def cold_kernels(command: str | None = None, config: Any = None) -> list[str]:
    """Names of the kernels numba would compile (no cache entry for their current source): of
    ``command``'s stages (``COMMAND_STAGES``; ``config``: its config, default ``DEFAULT_CONFIG``),
    or of every kernel module when ``command`` is None (but ``NOT_IN_WARM_UP`` and the
    ``INNER_MODULES``, whose callers' entries speak for them)."""
    found = kernels()
    if command is None:
        names = [name for name in found
                 if name not in NOT_IN_WARM_UP and name.rsplit(".", 1)[0] not in INNER_MODULES]
    else:
        names = list(dict.fromkeys(name for stage in stages_of(command, config)
                                    for name in stage_kernels(stage, config)))
    return [name for name in names if not found[name].signatures and not _has_valid_cache(found[name])]


# ----------------------------------------------------------------------------- the warm-up stages
_MODEL = "flexcapture_env.model._kernel."
#: the config of the stages when the command names none (the CLI's default)
DEFAULT_CONFIG = "three_link"


@dataclass(frozen=True)
class Stage:
    """One warm-up stage: ``run(config)`` runs a code path of a command cheaply, compiling what it
    calls; ``kernels(cfg)`` (of the loaded config) names the kernels it compiles that the command
    calls from Python - the stage's cold check (a kernel compiled only into another one needs no
    entry of its own). ``second_process``: run in the warm-up's second interpreter."""

    what: str
    run: Callable[[Any], None]
    kernels: Callable[[Any], tuple[str, ...]]
    second_process: bool = False


def _integrator_kernel(cfg) -> str:
    """The kernel ``Stepper.advance`` calls for the config's integrator."""
    return (_MODEL + "avf_run" if cfg.simulation.integrator == "avf"
            else "flexcapture_env.sim._midpoint_kernel.midpoint_run")


def _robot_at_rest(config):
    """(config, robot, q0, qd0) of ``config``; building the robot compiles ``damping_matrix``."""
    from flexcapture_env.config import load_config
    from flexcapture_env.model import FlexibleSpaceRobot

    cfg = load_config(config)
    robot = FlexibleSpaceRobot(cfg)
    q0, qd0 = robot.zero_state()
    return cfg, robot, q0, qd0


def _stage_integrator(config) -> None:
    """One physics step of the robot at rest with the config's integrator (``Stepper.advance``, as
    the mission's world and ``simulate`` call it)."""
    import numpy as np

    from flexcapture_env.sim.stepper import Stepper

    cfg, robot, q0, qd0 = _robot_at_rest(config)
    stepper = Stepper(robot, integrator=cfg.simulation.integrator)
    # (q, qd, p) at rest: p = M qd = 0, so Stepper.start's kernel (the plan stage's) is not needed here
    state = (np.array(q0, dtype=float), np.array(qd0, dtype=float), np.zeros(robot.n_dof))
    stepper.advance(state, np.zeros(robot.n_dof), 0.0, cfg.simulation.dt_s, 1)


def _stage_contact(config) -> None:
    """One physics step of the mission's world in contact substeps (``CaptureWorld``'s compiled
    contact step, robot and target at rest and apart)."""
    import numpy as np

    from flexcapture_env.model.target import TargetBody
    from flexcapture_env.sim.capture import CaptureWorld

    cfg, robot, q0, qd0 = _robot_at_rest(config)
    world = CaptureWorld(robot, TargetBody.at_rest(cfg.target), cfg.contact, cfg.capture, cfg.simulation.dt_s,
                         q0, qd0, integrator=cfg.simulation.integrator)
    world._contact_step_compiled(np.zeros(robot.n_dof))


def _stage_plan(config) -> None:
    """The mission's plan (free-floating IK), history record and first computed torque."""
    from flexcapture_env.config import load_config
    from flexcapture_env.mission import CaptureMission

    mission = CaptureMission(load_config(config))
    mission.baseline_torque()


def _stage_options(config) -> None:
    """The controllers' optional rigid-equivalent outputs (``pd``, ``computed_torque`` options)."""
    from flexcapture_env.control.rigid_equivalent import RigidEquivalent

    _, robot, q0, qd0 = _robot_at_rest(config)
    RigidEquivalent(robot).outputs(q0, qd0)


def _stage_model(config) -> None:
    """What ``flexcapture simulate`` evaluates beside the steps: modes, mass matrix, momentum, the
    start state."""
    from flexcapture_env.sim.stepper import Stepper

    cfg, robot, q0, qd0 = _robot_at_rest(config)
    robot.natural_frequencies(q0, fixed=robot.locked_arm_indices())
    robot.mass_matrix(q0)
    robot.momentum(q0, qd0)
    Stepper(robot, integrator=cfg.simulation.integrator).start(q0, qd0)


def _env_steps(n_robots: int) -> None:
    import numpy as np

    from flexcapture_env.envs.vector_env import FlexCaptureVectorEnv

    venv = FlexCaptureVectorEnv(num_envs=n_robots)
    venv.reset(seed=0)
    venv.step(np.zeros(venv.action_space.shape, dtype=np.float32))
    venv.close()


def _stage_env(config) -> None:
    """FlexCapture-v0 and a vector env of two robots: the batched core's serial step."""
    import gymnasium as gym
    import numpy as np

    env = gym.make("flexcapture_env:FlexCapture-v0")
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    env.close()
    _env_steps(2)
    _compiled_plan(config)


def _compiled_plan(config) -> None:
    """A plan through the compiled IK (``backend="compiled"``: FlexCaptureTumbling-v1's planner)."""
    from flexcapture_env.config import load_config
    from flexcapture_env.mission import CaptureMission
    from flexcapture_env.planning import plan_capture_trajectory

    mission = CaptureMission(load_config(config))
    plan_capture_trajectory(mission.model, mission.world.q, mission.capture_point, mission.plan.duration_s,
                            mode=mission.settings.plan_mode, backend="compiled")
    _compiled_match_check(mission)


#: the warm-up's spinning target [rad/s] and the elbow of its match check, far from the hand [m]
_CHECK_SPIN_RAD_S, _CHECK_ELBOW_M = 0.5, (10.0, 10.0)


def _compiled_match_check(mission) -> None:
    """The match's last-link check of FlexCaptureTumbling-v1's planner (``_clearance_kernel``), on a
    match of the mission's target spinning."""
    import numpy as np

    from flexcapture_env.model.target import TargetBody
    from flexcapture_env.planning._clearance_kernel import match_link_crosses_body
    from flexcapture_env.planning.handle_matching import HandleMatch
    from flexcapture_env.sim._contact_kernel import N_TGT

    cfg = mission.config
    target = TargetBody(cfg.target, np.array(mission.world.target.pose, dtype=float),
                        np.array([0.0, 0.0, _CHECK_SPIN_RAD_S]))
    match = HandleMatch.for_arrival(target, 0.0, cfg.mission, cfg.contact.gripper_radius_m)
    match_link_crosses_body(match.packed, np.array([match.start_s]), np.array(_CHECK_ELBOW_M), 0.1, np.zeros(N_TGT),
                            target.pose, target.velocity)


def _stage_env_parallel(config) -> None:
    """A vector env of ``PARALLEL_MIN_ROBOTS`` robots: the batched core's parallel step."""
    from flexcapture_env.envs._core_kernel import PARALLEL_MIN_ROBOTS

    _env_steps(PARALLEL_MIN_ROBOTS)


#: the spatial stages' robot (their kernels do not depend on the config: one compiled chain for any spatial robot)
SPATIAL_CONFIG = "seven_dof"
#: the target of the spatial stage's coast: an asymmetric body [kg, kg m^2] spun about an off-principal axis [rad/s]
_COAST_MASS_KG, _COAST_MOMENTS_KGM2, _COAST_SPIN_RAD_S = 1.0, (1.0, 2.0, 3.0), 0.1
_SPATIAL = "flexcapture_env.spatial."


def _stage_spatial(config) -> None:
    """The spatial model's compiled step (``spatial.stepper.warm_up``: two projected midpoint steps of
    seven_dof), the chain kernel's other entry points (forward dynamics, its work-array views) and the
    target's torque-free coast (``FreeRigidBody``)."""
    import numpy as np

    from flexcapture_env.config import load_config
    from flexcapture_env.model import FlexibleSpaceRobot
    from flexcapture_env.spatial import _chain_kernel, stepper
    from flexcapture_env.spatial.rigid_body import FreeRigidBody, MassProperties, RigidBodyState

    stepper.warm_up()
    robot = FlexibleSpaceRobot(load_config(SPATIAL_CONFIG))
    q, v = robot.zero_state()
    fpar, ipar = robot.evaluator.fpar, robot.evaluator.ipar
    work = _chain_kernel.workspace(ipar)
    _chain_kernel.forward_dynamics(fpar, ipar, q, v, np.zeros(robot.nv), np.empty(robot.nv), work)
    _chain_kernel.views(ipar, work)
    body = FreeRigidBody(MassProperties(_COAST_MASS_KG, np.diag(_COAST_MOMENTS_KGM2)),
                         RigidBodyState.spinning((1.0, 1.0, 1.0), _COAST_SPIN_RAD_S))
    body.coast(1.0, 1.0)


def _stage_spatial_avf(config) -> None:
    """One AVF step of seven_dof (``SpatialStepper(robot, "avf")``, the compiled ``_avf_kernel``)."""
    import numpy as np

    from flexcapture_env.config import load_config
    from flexcapture_env.model import FlexibleSpaceRobot
    from flexcapture_env.spatial.stepper import WARM_UP_JOINT_RATE_RAD_S, WARM_UP_STEP_S, SpatialStepper

    robot = FlexibleSpaceRobot(load_config(SPATIAL_CONFIG))
    stepper = SpatialStepper(robot, integrator="avf")
    q, v = robot.zero_state()
    v[robot.joint_slice] = WARM_UP_JOINT_RATE_RAD_S
    stepper.advance(stepper.start(q, v), np.zeros(robot.nv), 0.0, WARM_UP_STEP_S, 1)


_PLAN_KERNELS = (_MODEL + "damping_matrix", _MODEL + "generalized_momentum", _MODEL + "dynamics",
                 "flexcapture_env.planning._ik_kernel.task_direction", _MODEL + "elastic",
                 "flexcapture_env.control._kernel.rigid_equivalent_state")
#: name -> stage, in the order ``flexcapture compile`` runs them
STAGES: dict[str, Stage] = {
    "integrator": Stage("integrator: the robot's physics step", _stage_integrator,
                        lambda cfg: (_MODEL + "damping_matrix", _integrator_kernel(cfg)), second_process=True),
    "contact": Stage("contact: the world's contact substeps", _stage_contact,
                     lambda cfg: ("flexcapture_env.sim._contact_kernel.contact_substeps",), second_process=True),
    "plan": Stage("model, planner, controllers: the mission's plan and torques", _stage_plan,
                  lambda cfg: _PLAN_KERNELS),
    "options": Stage("controller options: the rigid-equivalent outputs", _stage_options,
                     lambda cfg: ("flexcapture_env.control._kernel.rigid_equivalent_outputs",)),
    "model": Stage("model: modes, mass matrix, momentum (simulate's summary)", _stage_model,
                   lambda cfg: (_MODEL + "damping_matrix", _MODEL + "dynamics", _MODEL + "elastic",
                                _MODEL + "generalized_momentum")),
    "env": Stage("env: FlexCapture-v0 and a vector env (the batched core, serial step)", _stage_env,
                 lambda cfg: (*_PLAN_KERNELS, "flexcapture_env.planning._ik_kernel.ik_along_path",
                              "flexcapture_env.envs._core_kernel.start_episode",
                              "flexcapture_env.envs._core_kernel.core_step_serial",
                              "flexcapture_env.envs._observation_kernel.scale_row",
                              "flexcapture_env.envs.rewards._evaluate")),
    "env_parallel": Stage("env: a vector env of 8 robots (the batched core, parallel step)", _stage_env_parallel,
                          lambda cfg: ("flexcapture_env.envs._core_kernel.core_step_parallel",)),
    "spatial": Stage("spatial model: the compiled step, chain and target coast", _stage_spatial,
                     lambda cfg: (_SPATIAL + "_stepper_kernel.advance", _SPATIAL + "_chain_kernel.evaluate",
                                  _SPATIAL + "_chain_kernel.stiffness", _SPATIAL + "_chain_kernel._sizes",
                                  _SPATIAL + "_chain_kernel.forward_dynamics", _SPATIAL + "_chain_kernel.views",
                                  _SPATIAL + "_rigid_body_kernel.coast_principal")),
    "spatial_avf": Stage("spatial model: the AVF step", _stage_spatial_avf,
                         lambda cfg: (_SPATIAL + "_avf_kernel.avf_step",), second_process=True),
}
#: the stages each ``flexcapture`` command runs before its work when one of their kernels is cold
COMMAND_STAGES: dict[str, tuple[str, ...]] = {
    "baseline": ("plan", "integrator", "contact"),
    "simulate": ("model", "integrator"),
    "train": ("env", "env_parallel"),
    "sweep": ("env", "env_parallel"),
    "evaluate": ("env",),
    "compare": ("env",),
    "report": ("env",),
    "compile": tuple(STAGES),
}


#: the stages of each command for a spatial config (``model: spatial``), which the planar stages cannot run
SPATIAL_COMMAND_STAGES: dict[str, tuple[str, ...]] = {
    "simulate": ("spatial",),
    "compile": ("spatial", "spatial_avf"),
}


def _is_spatial(config: Any) -> bool:
    from flexcapture_env.config import SpatialConfig, load_config

    return config is not None and isinstance(load_config(config), SpatialConfig)


def stages_of(command: str, config: Any = None) -> tuple[str, ...]:
    """The stage names of ``command`` for ``config`` (``COMMAND_STAGES``, or ``SPATIAL_COMMAND_STAGES`` for
    a spatial config; a command not listed there: all of that table's ``compile`` stages)."""
    table = SPATIAL_COMMAND_STAGES if _is_spatial(config) else COMMAND_STAGES
    return table.get(command, table["compile"])


def stage_kernels(name: str, config: Any = None) -> tuple[str, ...]:
    """The kernels stage ``name`` compiles for ``config`` (default ``DEFAULT_CONFIG``)."""
    from flexcapture_env.config import load_config

    return STAGES[name].kernels(load_config(DEFAULT_CONFIG if config is None else config))


def cold_stages(command: str, config: Any = None) -> list[str]:
    """The stages of ``command`` with a cold kernel (those its warm-up runs)."""
    cold = set(cold_kernels(command, config))
    return [name for name in stages_of(command, config) if cold.intersection(stage_kernels(name, config))]


# ----------------------------------------------------------------------------- running them

def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


#: the second process's program (not ``-m flexcapture_env.compile``: the package imports this module
#: first, and runpy would then run a second copy of it)
SECOND_PROCESS_CODE = "import sys; from flexcapture_env.compile import main; sys.exit(main(sys.argv[1:]))"


@dataclass
class _SecondProcess:
    """The interpreter running some stages (``main(["--stages", ...])``); its output goes to files
    (nothing blocks on a full pipe)."""

    proc: subprocess.Popen
    out: Any
    err: Any

    def result(self) -> tuple[dict[str, float], str]:
        """({stage: seconds} of the stages it finished, the last line of its stderr if it failed),
        waiting for it."""
        code = self.proc.wait()
        self.out.seek(0)
        self.err.seek(0)
        done = {}
        for line in self.out.read().splitlines():
            tag, _, rest = line.partition(" ")
            if tag == "stage":
                name, seconds = rest.split()
                done[name] = float(seconds)
        return done, "" if code == 0 else (self.err.read().strip().splitlines() or [f"exit code {code}"])[-1]


@contextlib.contextmanager
def _second_process(names: list[str], config) -> Iterator[_SecondProcess]:
    """Start the interpreter running stages ``names``, this package first on its path; kill it if it
    still runs on the way out."""
    root = str(Path(__file__).resolve().parent.parent)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p))
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen([sys.executable, "-c", SECOND_PROCESS_CODE, "--stages", ",".join(names),
                                 "--config", str(config)], stdout=out, stderr=err, env=env, text=True)
        try:
            yield _SecondProcess(proc, out, err)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()


def warm_up(report: Callable[[str], None] | None = None, stages: Iterable[str] | None = None,
            config: Any = None) -> float:
    """Run the stages ``stages`` (default: all of ``STAGES``) for ``config`` (default
    ``DEFAULT_CONFIG``), compiling what is not cached; the ``second_process`` ones in a second
    interpreter alongside when there are two cores (stages it fails are run here). ``report`` gets
    one line per stage as it ends. Returns the wall time [s]."""
    names = list(STAGES) if stages is None else list(stages)
    config = DEFAULT_CONFIG if config is None else config
    start = time.perf_counter()
    aside = [n for n in names if STAGES[n].second_process] if _cores() >= 2 and serialise_cache_writes() else []
    ended = []

    def done(name: str, seconds: float, where: str = "") -> None:
        ended.append(name)
        if report is not None:
            report(f"  [{len(ended)}/{len(names)}] {STAGES[name].what}{where}: {seconds:.1f} s")

    def run_here(name: str) -> None:
        t0 = time.perf_counter()
        STAGES[name].run(config)
        done(name, time.perf_counter() - t0)

    with contextlib.ExitStack() as stack:
        worker = stack.enter_context(_second_process(aside, config)) if aside else None
        for name in names:
            if name not in aside:
                run_here(name)
        if worker is not None:
            finished, error = worker.result()
            for name in aside:
                if name in finished:
                    done(name, finished[name], " (second process, alongside)")
            for name in aside:
                if name not in finished:
                    if report is not None:
                        report(f"  the second process stopped ({error}); compiling {name} here")
                    run_here(name)
    return time.perf_counter() - start


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def ensure_compiled(command: str = "compile", config: Any = None, report: Callable[[str], None] = _stderr,
                    prefix: str = "flexcapture") -> bool:
    """If a kernel of ``command`` (``COMMAND_STAGES``, for ``config``) is cold, say so (``NOTICE``),
    run the stages with a cold kernel, a line per stage, and return True; else do nothing and return
    False. The closing line names any kernel still not cached (it then compiles on first use)."""
    stages = cold_stages(command, config)
    if not stages:
        return False
    report(f"{prefix}: {NOTICE} ...")
    wall = warm_up(report, stages, config)
    left = cold_kernels(command, config)
    report(f"{prefix}: compiled in {wall:.0f} s" + (f"; not cached yet: {', '.join(left)}" if left else ""))
    return True


def _run_stages(names: list[str], config) -> int:
    """The second process of :func:`warm_up`: run the stages, a line ``stage NAME SECONDS`` each."""
    serialise_cache_writes()
    for name in names:
        t0 = time.perf_counter()
        STAGES[name].run(config)
        print(f"stage {name} {time.perf_counter() - t0:.3f}", flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m flexcapture_env.compile", description=__doc__.split("\n")[0])
    parser.add_argument("--check", action="store_true", help="only list the kernels not compiled yet (exit 1 if any)")
    parser.add_argument("--command", choices=sorted(set(COMMAND_STAGES) - {"compile"}), default=None,
                        help="only the kernels this flexcapture command uses (default: every kernel)")
    parser.add_argument("--config", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--stages", default=None, help=argparse.SUPPRESS)  # warm_up()'s second process
    args = parser.parse_args(argv)
    if args.stages is not None:
        return _run_stages(args.stages.split(","), args.config)
    if args.check:
        return _check(args.command, args.config)
    command = args.command or "compile"
    cold = cold_kernels(args.command, args.config)
    scope = f"the kernels of flexcapture {args.command}" if args.command else f"every kernel ({len(kernels())})"
    if not cold:
        print(f"{scope} compiled and cached; nothing to do")
        return 0
    print(f"{_kernel_count(len(cold))} to compile ({scope}): {NOTICE}", flush=True)
    wall = warm_up(lambda line: print(line, flush=True), cold_stages(command, args.config), args.config)
    left = cold_kernels(args.command, args.config)
    print(f"done in {wall:.0f} s" + (f"; still not cached: {', '.join(left)}" if left else "; cached for later runs"))
    return 0


def _check(command: str | None, config) -> int:
    """``--check``: the cold kernels (of ``command``, or all), then one line per command."""
    cold = cold_kernels(command, config)
    for name in cold:
        print(name)
    if command is not None:
        print(f"{_kernel_count(len(cold))} of flexcapture {command} not compiled yet" if cold
              else f"the kernels of flexcapture {command} are compiled and cached")
        return 1 if cold else 0
    print(f"{len(cold)} of {len(kernels())} kernels not compiled yet" if cold
          else "every kernel is compiled and cached")
    for line in command_summary(config):
        print(line)
    return 1 if cold else 0


def _kernel_count(n: int) -> str:
    return f"{n} kernel" + ("" if n == 1 else "s")


def command_summary(config: Any = None) -> list[str]:
    """One line per group of commands with the same stages: compiled, or how many kernels to compile."""
    groups: dict[tuple[str, ...], list[str]] = {}
    for command, names in COMMAND_STAGES.items():
        if command != "compile":
            groups.setdefault(names, []).append(command)
    lines = []
    for commands in groups.values():
        cold = cold_kernels(commands[0], config)
        lines.append(f"  {', '.join(commands)}: " + (f"{_kernel_count(len(cold))} to compile on the first run"
                                                       if cold else "compiled and cached"))
    return lines


if __name__ == "__main__":
    sys.exit(main())
