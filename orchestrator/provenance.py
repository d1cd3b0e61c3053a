"""The provenance of a run's numerics: what its numbers were computed with (docs/logs.md, "Provenance").

The last bits of a result depend on more than the code and its inputs: on the BLAS libraries numpy and scipy
load (OpenBLAS chooses a kernel for the CPU when it is loaded, ``OPENBLAS_CORETYPE`` overrides the choice, and
its thread count changes the order of its sums), on the CPU and on the C library's libm. ``gather`` records
them, once per run, in the master process, before the first step (``execution``): library versions, every
BLAS and OpenMP library loaded as threadpoolctl sees it (``threadpool_info``: version, kernel, threads), the CPU
model and SIMD extensions, the OS and C library, and the environment variables that choose kernels and threads.

The FMUs' worker processes (``isolation = "process"``) are forked from the master or started from its
interpreter with its environment: they load the same library files and choose the same kernels and thread
counts, so the master's view describes them too. An FMU run by another interpreter (``python = "PATH"``) may
load other libraries: its are not described.

scipy's BLAS is not loaded by the master itself (only numpy is imported): ``_load_scipy_blas`` loads the
shared library of ``scipy.linalg._fblas`` without importing scipy (which would cost about 0.5 s a run), so
that its dependencies — the BLAS the FMUs' scipy uses — are loaded and seen by threadpoolctl as they will be
in the FMUs' processes.
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib.machinery
import importlib.util
import os
import platform
from functools import cache
from importlib import metadata
from pathlib import Path

from .logformat import ProvenanceRecord

# SIMD extensions that decide which kernels numpy and OpenBLAS run (x86-64 and Arm names in /proc/cpuinfo)
PROVENANCE_CPU_FLAGS = ("sse2", "sse3", "ssse3", "sse4_1", "sse4_2", "avx", "avx2", "fma", "avx512f", "avx512dq",
                        "avx512bw", "avx512vl", "avx512_bf16", "amx_tile", "asimd", "sve", "sve2")
# environment variables that choose BLAS kernels and thread counts, or numpy's own SIMD dispatch
PROVENANCE_ENVIRONMENT = ("OPENBLAS_CORETYPE", "OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS",
                          "MKL_NUM_THREADS", "MKL_CBWR", "MKL_ENABLE_INSTRUCTIONS", "NPY_DISABLE_CPU_FEATURES")
CPUINFO = Path("/proc/cpuinfo")


def gather() -> ProvenanceRecord:
    """The provenance of the numerics of a run in this process (about 10 ms the first time, then the BLAS
    libraries' state only: what does not change while a process lives is found once, ``_fixed``)."""
    import threadpoolctl

    return ProvenanceRecord(**_fixed(), threadpools=tuple(threadpoolctl.threadpool_info()),
                            environment={name: os.environ[name] for name in PROVENANCE_ENVIRONMENT
                                         if name in os.environ})


@cache
def _fixed() -> dict[str, object]:
    """The part of the provenance fixed for the life of a process: Python, library versions, CPU, OS (and the
    BLAS libraries loaded, as the FMUs' processes will load them)."""
    import numpy  # noqa: F401 - loads numpy's BLAS (the orchestrator imports numpy anyway)

    _load_scipy_blas()
    model, flags = _cpu()
    libc, libc_version = platform.libc_ver()
    return {"python": f"{platform.python_implementation()} {platform.python_version()} ({platform.python_compiler()})",
            "numpy_version": _version("numpy"), "scipy_version": _version("scipy"),
            "threadpoolctl_version": _version("threadpoolctl"), "cpu_model": model, "machine": platform.machine(),
            "cpu_count": os.cpu_count(), "cpu_flags": flags, "platform": platform.platform(),
            "libc": f"{libc} {libc_version}".strip()}


def _version(distribution: str) -> str:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return "not installed"


def _cpu() -> tuple[str, tuple[str, ...]]:
    """The CPU's model name and its SIMD extensions among ``PROVENANCE_CPU_FLAGS`` (Linux: /proc/cpuinfo; other
    systems: ``platform.processor()`` and no flags)."""
    model, flags = "", set()
    try:
        with CPUINFO.open(encoding="utf-8", errors="replace") as cpuinfo:
            for line in cpuinfo:
                key, _, value = line.partition(":")
                key = key.strip().lower()
                if key == "model name" and not model:
                    model = value.strip()
                elif key in ("flags", "features") and not flags:
                    flags = set(value.split())
                if not line.strip() and (model or flags):  # the first processor's block is enough
                    break
    except OSError:
        pass
    return model or platform.processor(), tuple(f for f in PROVENANCE_CPU_FLAGS if f in flags)


def _load_scipy_blas() -> None:
    """Load the BLAS library of scipy's ``linalg`` (see the module docstring); nothing when scipy is absent."""
    spec = importlib.util.find_spec("scipy")  # finds the package without importing it
    if spec is None or spec.origin is None:
        return
    folder = Path(spec.origin).parent / "linalg"
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        library = folder / f"_fblas{suffix}"
        if library.is_file():
            try:
                ctypes.CDLL(str(library))  # its dependencies, the BLAS, are loaded and initialized with it
                return
            except OSError:
                break
    with contextlib.suppress(ImportError):
        import scipy.linalg  # noqa: F401 - another layout: import it, as the FMUs will
