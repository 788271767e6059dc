"""The numba cache of the kernel modules: which modules hold ``@njit(cache=True)`` kernels, their
cache entries dropped when a source they depend on changed, the cache-index writes serialised.

The bottom of the package: it imports none of the layers' modules at import time, and names the
kernel modules by string (``KERNEL_MODULES``), so every layer may call it - the env's batched core
(``envs.batched``) before its kernels load, the warm-up and the commands (``flexcapture_env.compile``)
through :func:`kernels`, which imports the kernel modules when called.

Stale caches: numba keys each cache entry on the source file of the function itself, so a
kernel that calls a kernel of another module (the batched core calls the world, contact,
integrator, law and model kernels) keeps running the old callee's machine code after that
module changes - measured: the core kept a replaced integrator and differed from the readable
path by 3e-9. :func:`invalidate_stale_caches` keeps a digest of every kernel module and of the
modules whose constants they compile in (``DEPENDENCY_MODULES``) beside the cache files and
deletes the cache of every kernel module when it changes; :func:`kernels` runs it first, and so
do ``BatchedCapture`` and the ``flexcapture`` commands.

Two processes compiling at once: numba reads a function's cache index, adds its entry and
writes the index back without a lock, so two processes adding entries to one function's index
together can drop one or give two entries one data file. The warm-up's processes take a file
lock around each such write (:func:`serialise_cache_writes`).
"""
from __future__ import annotations

import hashlib
import importlib
import importlib.util
import os
from pathlib import Path

#: the modules with ``@njit(cache=True)`` kernels (``tests/test_compile.py`` checks the list)
KERNEL_MODULES = (
    "flexcapture_env.model._linalg",
    "flexcapture_env.model._kernel",
    "flexcapture_env.model._momentum_kernel",
    "flexcapture_env.planning._ik_kernel",
    "flexcapture_env.planning._reference_kernel",
    "flexcapture_env.planning._clearance_kernel",
    "flexcapture_env.sim._midpoint_kernel",
    "flexcapture_env.sim._contact_kernel",
    "flexcapture_env.sim._world_kernel",
    "flexcapture_env.control._kernel",
    "flexcapture_env.control._laws_kernel",
    "flexcapture_env.control._wheel_kernel",
    "flexcapture_env.envs._core_kernel",
    "flexcapture_env.envs._observation_kernel",
    "flexcapture_env.envs.rewards",
    "flexcapture_env.spatial._rigid_body_kernel",
    "flexcapture_env.spatial._chain_kernel",
    "flexcapture_env.spatial._stepper_kernel",
    "flexcapture_env.spatial._avf_kernel",
)
#: modules whose module-level constants the kernels compile in (offsets, tolerances, quadrature)
DEPENDENCY_MODULES = (
    "flexcapture_env.model.parameters",
    "flexcapture_env.model.beam",
    "flexcapture_env.sim.stepper",
    "flexcapture_env.planning.handle_matching",
    "flexcapture_env.spatial.beam3d",
    "flexcapture_env.spatial.chain_parameters",
    "flexcapture_env.spatial.flexible_link",
    "flexcapture_env.spatial.avf",
)
#: the digest file written beside the cache entries of the kernel modules
STAMP_NAME = "flexcapture_kernels.sha256"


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


def serialise_cache_writes() -> bool:
    """Take a file lock (``CACHE_LOCK_NAME`` in the cache folder) around each write of numba's cache
    index in this process (module docstring). False if numba's internals or the platform do not
    allow it (then the warm-up runs in one process)."""
    try:
        import fcntl

        from numba.core.caching import IndexDataCacheFile
    except ImportError:
        return False
    save = getattr(IndexDataCacheFile, "save", None)
    if save is None:
        return False
    if getattr(save, "serialised", False):
        return True

    def locked_save(self, key, data):
        folder = getattr(self, "_cache_path", None)
        if folder is None:  # numba internals changed: write as numba does
            return save(self, key, data)
        with open(os.path.join(folder, CACHE_LOCK_NAME), "a") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            try:
                return save(self, key, data)
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)

    locked_save.serialised, locked_save.wrapped = True, save
    IndexDataCacheFile.save = locked_save
    return True


#: the lock file of :func:`serialise_cache_writes`, one per cache folder
CACHE_LOCK_NAME = "flexcapture_cache.lock"
