"""The numba warm-up (``flexcapture_env.compile``), the first-run notice and ``python -m flexcapture_env``."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest
from warm_up_job import ROOT, python_env

import flexcapture_env
from agents import baseline_cmd
from agents.cli import main as cli_main
from flexcapture_env import __main__ as package_main
from flexcapture_env import compile as kernels

PACKAGE = Path(flexcapture_env.__file__).parent


def run_python(*args: str, cache_dir: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, env=python_env(cache_dir), cwd=ROOT,
                          timeout=600, check=False)


def test_kernel_modules_list_every_cached_kernel():
    """KERNEL_MODULES names every module with an @njit(cache=True) kernel, and kernels() finds each one."""
    decorated = {}
    for path in PACKAGE.rglob("*.py"):
        # "@njit(cache=True)" decorators and "name = njit(cache=True, ...)(f)" assignments
        n = len(re.findall(r"^(?:@|\w+ = )njit\(cache=True[,)]", path.read_text(), flags=re.MULTILINE))
        if n:
            decorated[".".join(path.relative_to(ROOT).with_suffix("").parts)] = n
    assert set(decorated) == set(kernels.KERNEL_MODULES)
    found = kernels.kernels()
    for module, n in decorated.items():
        assert sum(name.rsplit(".", 1)[0] == module for name in found) == n, module
    assert set(kernels.NOT_IN_WARM_UP) <= set(found)


def test_no_two_kernels_share_a_cache_entry():
    """numba keys its on-disk cache on the Python function, not on the compile flags: two
    dispatchers of one function (e.g. ``njit(parallel=True)(f)`` beside ``njit(f)``) would load
    each other's machine code. Every cached kernel has its own index file."""
    found = kernels.kernels()
    index = {}
    for name, dispatcher in found.items():
        path = dispatcher._cache._cache_file._index_path
        assert path not in index, f"{name} and {index[path]} share the cache index {path}"
        index[path] = name
    assert len(index) == len(found)


def test_an_empty_cache_is_detected_without_compiling(tmp_path):
    """With an empty NUMBA_CACHE_DIR every kernel of the warm-up is reported cold (but those
    compiled only into the batched core, ``INNER_MODULES``: the core's entry speaks for them),
    and checking compiles nothing (the cache stays empty)."""
    proc = run_python("-m", "flexcapture_env.compile", "--check", cache_dir=tmp_path)
    found = kernels.kernels()
    inner = [name for name in found if name.rsplit(".", 1)[0] in kernels.INNER_MODULES]
    assert inner and "flexcapture_env.envs._core_kernel.core_step_serial" in found
    n_warm_up = len(found) - len(kernels.NOT_IN_WARM_UP) - len(inner)
    assert proc.returncode == 1, proc.stderr
    assert f"{n_warm_up} of {len(kernels.kernels())} kernels not compiled yet" in proc.stdout
    assert not any(tmp_path.rglob("*.nbi"))


@pytest.mark.slow
def test_warm_up_compiles_what_the_main_jobs_use(warm_up_job):
    """From an empty cache, in a fresh interpreter: warm_up() compiles every kernel but
    NOT_IN_WARM_UP, the baseline mission of paper_2link at its own 1 ms step and a
    FlexCapturePaper-v0 episode compile nothing more, and the next interpreter finds it all cached
    (``warm_up_job.SCRIPT``; the interpreter runs beside the suite from collection on)."""
    code, stdout, stderr = warm_up_job.result()
    assert code == 0, stderr
    lines = dict(line.split(" ", 1) for line in stdout.strip().splitlines())
    found = kernels.kernels()
    inner = [name for name in found if name.rsplit(".", 1)[0] in kernels.INNER_MODULES]  # the core speaks for them
    assert int(lines["cold_before"]) == len(found) - len(kernels.NOT_IN_WARM_UP) - len(inner)
    assert lines["unsigned"] == str(sorted(kernels.NOT_IN_WARM_UP))
    assert lines["cold"] == "[]" and lines["new"] == "[]"
    proc = run_python("-m", "flexcapture_env.compile", "--check", cache_dir=warm_up_job.cache_dir)
    assert proc.returncode == 0 and "every kernel is compiled and cached" in proc.stdout


def _cli_with(monkeypatch, cold: list[str]) -> list[str]:
    calls = []
    monkeypatch.setattr(kernels, "cold_kernels", lambda: cold)
    monkeypatch.setattr(kernels, "warm_up", lambda report=None: calls.append(report) or 61.0)

    def mission_fails(*args, **kwargs):
        raise ValueError("the mission stops here")

    monkeypatch.setattr(baseline_cmd, "run", mission_fails)
    assert cli_main(["baseline"]) == 2  # fails after the compile step
    return calls


def test_cli_announces_compiling_only_with_a_cold_cache(monkeypatch, capsys):
    calls = _cli_with(monkeypatch, ["flexcapture_env.model._kernel.mass_matrix"])
    err = capsys.readouterr().err.splitlines()
    assert len(calls) == 1
    assert err[0] == f"flexcapture baseline: {kernels.NOTICE} ..."
    assert err[1] == "flexcapture baseline: compiled in 61 s" and "the mission stops here" in err[2]
    assert _cli_with(monkeypatch, []) == []
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "the mission stops here" in err[0]


def test_python_m_flexcapture_env_lists_the_ids_and_commands():
    proc = run_python("-m", "flexcapture_env")
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert out.startswith(f"flexcapture_env {flexcapture_env.__version__}:")
    for env_id, config, period_ms, dt_ms, integrator in (("FlexCapture-v0", "three_link", 10, 2.5, "midpoint"),
                                                         ("FlexCapturePaper-v0", "paper_2link", 2, 1, "avf")):
        steps = gym.spec(env_id).max_episode_steps
        assert re.search(rf"^  {env_id} +config {config} +control period {period_ms} ms, physics step {dt_ms} ms "
                         rf"\({integrator}\), max_episode_steps {steps}$", out, flags=re.MULTILINE), out
    assert "flexcapture baseline " in out and "python -m flexcapture_env.compile" in out
    assert re.search(r"^numba kernels: (compiled and cached|\d+ not compiled yet)", out, flags=re.MULTILINE)


def test_package_main_reports_cold_kernels(monkeypatch, capsys):
    monkeypatch.setattr(kernels, "cold_kernels", lambda: ["a", "b"])
    assert package_main.main([]) == 0
    assert "numba kernels: 2 not compiled yet" in capsys.readouterr().out


STALE_SCRIPT = """
from pathlib import Path
from flexcapture_env import compile as fc
from flexcapture_env.sim import _world_kernel
folder = Path(_world_kernel.world_period._cache._cache_path)
folder.mkdir(parents=True, exist_ok=True)
fake = folder / "_world_kernel.fake_entry-1.py311.nbi"
fake.write_bytes(b"stale")
(folder / fc.STAMP_NAME).write_text("not the digest\\n")
fc._checked = False
removed = fc.invalidate_stale_caches()
print("removed", removed, fake.exists(), (folder / fc.STAMP_NAME).read_text().strip() == fc.source_digest())
fake.write_bytes(b"kept")
fc._checked = False
print("again", fc.invalidate_stale_caches(), fake.exists())
print("folder", folder)
"""


def test_stale_caches_of_every_kernel_module_are_removed(tmp_path) -> None:
    """A changed kernel source (here: a stamp that does not match the sources) removes the cache
    entries of every kernel module - numba alone would keep a caller's machine code that has the
    old callee compiled in - and writes the new digest; a matching stamp removes nothing. In a
    fresh interpreter with a cache of its own: on the project's cache it would delete the machine
    code every later process of the suite (and of the user) then compiles again."""
    proc = run_python("-c", STALE_SCRIPT, cache_dir=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = dict(line.split(" ", 1) for line in proc.stdout.strip().splitlines())
    removed, fake_left, stamped = lines["removed"].split()
    assert int(removed) >= 1 and fake_left == "False" and stamped == "True"
    assert lines["again"] == "0 True"
    assert Path(lines["folder"]).is_relative_to(tmp_path)
