"""The warm-up check's fresh interpreter (``test_compile.test_warm_up_compiles_what_the_main_jobs_use``),
started beside the suite.

From an empty ``NUMBA_CACHE_DIR`` it compiles every kernel - about three minutes of one core, the
longest single item of the suite. ``conftest.py`` starts it as soon as collection has selected
that test, so it compiles on the second core while the other tests run on the first, and the
test only collects its output; deselected (``-m "not slow"``), it never starts.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import flexcapture_env

ROOT = Path(flexcapture_env.__file__).parent.parent
#: the longest wait for the interpreter [s] (a cold compile on a busy 2-core machine: ~4 min)
TIMEOUT_S = 900
#: warm_up() from an empty cache, then the main jobs' other paths: what they compile beyond it
SCRIPT = """
import gymnasium as gym, numpy as np
from flexcapture_env import compile as k, load_config
from flexcapture_env.mission import CaptureMission
print("cold_before", len(k.cold_kernels()))
k.warm_up()
sigs = {n: len(d.signatures) for n, d in k.kernels().items()}
print("unsigned", sorted(n for n, s in sigs.items() if s == 0))
print("cold", k.cold_kernels())
assert CaptureMission(load_config("paper_2link")).run().success
env = gym.make("flexcapture_env:FlexCapturePaper-v0")
env.reset(seed=3)
for _ in range(200):
    env.step(env.action_space.sample() * 0.1)
print("new", sorted(n for n, d in k.kernels().items() if len(d.signatures) != sigs[n]))
"""


def python_env(cache_dir: Path | None = None) -> dict[str, str]:
    """This interpreter's environment with the project on the path (and ``NUMBA_CACHE_DIR``)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = str(cache_dir)
    return env


class WarmUpJob:
    """``SCRIPT`` running in a fresh interpreter with an empty cache of its own."""

    def __init__(self) -> None:
        self.folder = Path(tempfile.mkdtemp(prefix="flexcapture_warm_up_"))
        self.cache_dir = self.folder / "numba_cache"
        self._out = open(self.folder / "stdout.txt", "w+")  # files, not pipes: nothing blocks on a full pipe
        self._err = open(self.folder / "stderr.txt", "w+")
        self.proc = subprocess.Popen([sys.executable, "-c", SCRIPT], stdout=self._out, stderr=self._err,
                                     env=python_env(self.cache_dir), cwd=ROOT, text=True)

    def result(self) -> tuple[int, str, str]:
        """(return code, stdout, stderr), waiting for the interpreter if it still runs."""
        code = self.proc.wait(timeout=TIMEOUT_S)
        self._out.seek(0)
        self._err.seek(0)
        return code, self._out.read(), self._err.read()

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self._out.close()
        self._err.close()
        shutil.rmtree(self.folder, ignore_errors=True)
