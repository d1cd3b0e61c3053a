"""The sweep fork server's last preload (orchestrator/sweep/preload.py): does, once, what every case would
otherwise do at its start, so that no forked case pays for it.

- **numba** (imported by a preloaded library such as lamberthub): a process sets up its CPU compilation target
  at its first compiled call (the registries of its implementations, LLVM: 0.4–0.6 s on a loaded 2-core
  machine), then loads the compiled function from numba's on-disk cache (0.05 s for lamberthub's Izzo solver);
  done here for every function the cache holds, each case inherits them compiled. Nothing when numba was not
  preloaded (``internals.initialize_numba``).
- **what a log records of the software** (``execution.software_versions``: versions and the git revision, which
  starts git) and the fixed part of its **provenance** (``provenance.gather``): found once, for the code the
  server's cases run.

A warm-up that fails is skipped: the cases then do the work themselves, as without it.
"""

import contextlib

from .. import internals, provenance
from ..execution import software_versions

with contextlib.suppress(Exception):
    internals.initialize_numba()
with contextlib.suppress(Exception):
    software_versions()
    provenance.gather()
