"""The few places where the orchestrator relies on library internals, fenced in one module.

Each is needed for a measured reason (below) and is checked by tests/orchestrator/test_internals.py, which fails
loudly when the pinned fmpy or Python versions stop providing what is used here.

1. **fmpy's function table** (``FMU2Slave._functions``): the stepping loop calls the FMU's C functions through
   prototypes taking plain addresses, 0.35–0.45 µs a call less than fmpy's checked ctypes functions
   (docs/benchmarks.md). fmpy keeps the loaded functions in that private dict; there is no public accessor.
2. **multiprocessing's preparation data** (``multiprocessing.spawn.get_preparation_data``): a sweep's case
   process (forked from a forkserver) would otherwise re-import the parent's ``__main__`` (pytest, a bench
   script, the dask worker command: about 0.2 s a case) although no target lives there; and the ``daemon`` flag
   of the current process (``_config``), lifted while a case starts because a Dask worker is daemonic and
   multiprocessing refuses children of daemonic processes (a case process is reaped by its own parent thread);
   and multiprocessing's temporary folder (``_config["tempdir"]``), where its fork server listens on a Unix
   socket: under a long ``TMPDIR`` (a CI runner's, a pytest ``tmp_path``) the socket's path passes the 107
   bytes Linux allows and every case failed ("AF_UNIX path too long"); such a process gets a folder under
   /tmp instead (``short_socket_folder``; Python 3.11's ``util.get_temp_dir`` does not, and that is the
   folder it would make, with the same clean-up).
3. **numba's compilation target and cache index** (``numba.core.registry.cpu_target``, ``FunctionCache``'s
   index): a sweep's fork server initializes the target once and loads every compiled function numba's
   on-disk cache holds for the functions of its preloaded modules (``initialize_numba``), so that the cases it
   forks do not each spend 0.4–0.6 s on the target and 0.05 s on the cache at their first compiled call
   (orchestrator/sweep/warmup.py). numba has no public call for either.
4. **``os._exit`` at the end of a process that loaded an FMU**: a pythonfmu FMU's shared library stays mapped
   (freeing it would crash a later garbage collection), and its C++ static objects, destroyed after the
   interpreter is finalized, can corrupt the heap at exit ("corrupted double-linked list") after all work is
   done. Such a process flushes its output and ends with ``os._exit``.
5. **The fork server's liveness pipe** (``multiprocessing.forkserver._forkserver._forkserver_alive_fd``): the
   fork server ends when the write end of this pipe, held by the process that started it, reaches end of file
   — but every child it forks inherits a copy (so that a child could use the same server), and a sweep's case
   that hangs then keeps the server, and itself, alive after the sweep process was killed (issue 21). A case
   process never starts cases of its own: it closes its copy at once (``forget_fork_server``).
6. **genpy's temporary modules** (mcap-ros1-support's vendored ``genpy.dynamic``): the ROS 1 decoder of a
   schema is a Python module genpy writes into a new folder ``<tmp>/genpy_*``, appends to ``sys.path`` and
   imports, leaving the folder's removal to ``atexit`` — which ``os._exit`` (above; and every multiprocessing
   child) skips: one folder left in the temporary directory per schema and process (9 384 on this machine after
   two days of tests and replays). ``drop_generated_modules`` deletes the module's files once it is imported,
   takes the folder off ``sys.path``, and leaves the empty folder to genpy's ``atexit`` call, or to
   ``end_process``.
7. **foxglove's channel registry** (``foxglove.channel._channels_by_id``): every ``foxglove.Channel`` enters a
   module-level dict that nothing ever empties, ``close()`` included, so each run's channels (and their
   schemas) stayed in the process: about 2 channels and 30 KB a run, which a sweep's case process that runs
   case after case, or a notebook, accumulates. A recorder closes its channels and takes them out of the
   registry when it closes (``forget_foxglove_channels``).
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
from collections.abc import Callable, Iterator, Mapping
from typing import Any

# ----------------------------------------------------------------------------------------------- 1. fmpy


def fmpy_functions(fmu: Any) -> Mapping[str, Any]:
    """The ctypes functions an instantiated fmpy ``FMU2Slave`` has loaded, by FMI name (``fmi2DoStep``, …)."""
    return fmu._functions


# ----------------------------------------------------------------------------------------------- 2. multiprocessing

_start_lock = threading.Lock()  # multiprocessing is imported by the first start (a command may never need it)
_original_preparation_data: Callable[[str], dict[str, Any]] | None = None  # multiprocessing's, while patched


def _preparation_data_without_main(name: str) -> dict[str, Any]:
    data = _original_preparation_data(name)
    data.pop("init_main_from_name", None)
    data.pop("init_main_from_path", None)
    return data


_SUN_PATH_MAX = 107  # bytes of a Unix socket's path on Linux (sockaddr_un.sun_path, less its NUL)
_LISTENER_NAME = len("/pymp-XXXXXXXX/listener-XXXXXXXX")  # what multiprocessing adds to the temporary folder


def short_socket_folder() -> None:
    """Before a fork server starts: when the system's temporary folder is too long a base for
    multiprocessing's Unix sockets, give this process a multiprocessing folder under /tmp (see 2. above)."""
    import multiprocessing.process
    import multiprocessing.util
    import shutil
    import tempfile

    config = multiprocessing.process.current_process()._config
    if config.get("tempdir") or len(os.fsencode(tempfile.gettempdir())) + _LISTENER_NAME <= _SUN_PATH_MAX:
        return
    for base in ("/tmp", "/var/tmp", "/dev/shm"):
        try:
            folder = tempfile.mkdtemp(prefix="pymp-", dir=base)
        except OSError:
            continue
        multiprocessing.util.Finalize(None, multiprocessing.util._remove_temp_dir, args=(shutil.rmtree, folder),
                                      exitpriority=-100)
        config["tempdir"] = folder
        return


@contextlib.contextmanager
def starting_child_process() -> Iterator[None]:
    """Around ``Process.start()``: the child does not re-import ``__main__``, and a daemonic parent (a Dask
    worker) may start it. One start at a time (the patch is process-wide)."""
    import multiprocessing
    import multiprocessing.spawn

    global _original_preparation_data
    with _start_lock:
        original = _original_preparation_data = multiprocessing.spawn.get_preparation_data
        me = multiprocessing.current_process()
        daemonic = me._config.get("daemon", False)
        if daemonic:
            me._config["daemon"] = False
        multiprocessing.spawn.get_preparation_data = _preparation_data_without_main
        try:
            yield
        finally:
            multiprocessing.spawn.get_preparation_data = original
            if daemonic:
                me._config["daemon"] = True


# ----------------------------------------------------------------------------------------------- 3. numba


def initialize_numba() -> int:
    """If numba is imported: set up its CPU target (its implementation registries), then load into every
    numba-compiled function of the loaded modules the versions that numba's on-disk cache holds for it, for this
    CPU and this function's code (what its first call would load; nothing is compiled). The number loaded."""
    if "numba" not in sys.modules:
        return 0
    from numba.core.caching import FunctionCache
    from numba.core.dispatcher import Dispatcher
    from numba.core.registry import cpu_target

    cpu_target.target_context.refresh()
    modules = [m for name, m in list(sys.modules.items()) if m is not None and name.partition(".")[0] != "numba"]
    functions = {id(f): f for m in modules for f in list(vars(m).values()) if isinstance(f, Dispatcher)}
    loaded = 0
    for function in functions.values():
        try:
            cache = FunctionCache(function.py_func)
            index = cache._cache_file._load_index()
            codegen = function.targetctx.codegen()
            signatures = [key[0] for key in index if key == cache._index_key(key[0], codegen)]
        except Exception:  # noqa: BLE001 - a function numba cannot cache, an unreadable index: left to its call
            continue
        if signatures:
            function.enable_caching()
            for signature in signatures:
                function.compile(signature)
                loaded += 1
    return loaded


# ----------------------------------------------------------------------------------------------- 4. process end

_FMUS_LOADED = False


def note_fmu_loaded() -> None:
    """Called when this process instantiates an FMU (see ``end_process``)."""
    global _FMUS_LOADED
    _FMUS_LOADED = True


def fmus_were_loaded() -> bool:
    """True once this process has instantiated an FMU."""
    return _FMUS_LOADED


def end_process(code: int) -> None:
    """End this process with exit status ``code``: ``os._exit`` after flushing when an FMU was loaded here,
    ``sys.exit`` otherwise."""
    if _FMUS_LOADED:
        remove_generated_folders()  # what genpy's atexit call would have removed (6.)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


# ----------------------------------------------------------------------------------------------- 4. forkserver


def forget_fork_server() -> None:
    """In a child of a multiprocessing fork server: close the inherited write end of the server's liveness
    pipe, so that the server ends (and its children get their parent-death signal) when the process that
    started it ends, however it ends."""
    import multiprocessing.forkserver as forkserver

    server = forkserver._forkserver
    fd = getattr(server, "_forkserver_alive_fd", None)
    if fd is not None:
        server._forkserver_alive_fd = None
        with contextlib.suppress(OSError):
            os.close(fd)


# ----------------------------------------------------------------------------------------------- 6. genpy

_GENERATED_FOLDERS: list[str] = []  # genpy's emptied folders, removed by end_process (or genpy's atexit call)


def drop_generated_modules(path_before: list[str]) -> None:
    """After genpy imported a generated decoder module: delete the files of every ``genpy_*`` folder that joined
    ``sys.path`` since it was ``path_before``, and take those folders off ``sys.path`` (see 6. above)."""
    import shutil

    known = set(path_before)
    for entry in [e for e in sys.path if e not in known and os.path.basename(e).startswith("genpy_")]:
        with contextlib.suppress(OSError):
            for name in os.listdir(entry):
                item = os.path.join(entry, name)
                if os.path.isdir(item) and not os.path.islink(item):
                    shutil.rmtree(item, ignore_errors=True)
                else:
                    os.unlink(item)
        with contextlib.suppress(ValueError):
            sys.path.remove(entry)
        _GENERATED_FOLDERS.append(entry)


def remove_generated_folders() -> None:
    """Remove genpy's emptied folders now, for a process that ends without running ``atexit`` (``end_process``,
    a pytest-xdist worker)."""
    while _GENERATED_FOLDERS:
        with contextlib.suppress(OSError):
            os.rmdir(_GENERATED_FOLDERS.pop())


# ----------------------------------------------------------------------------------------------- 7. foxglove


def forget_foxglove_channels(channels: list) -> None:
    """Close ``channels`` (``foxglove.Channel``) and take them out of foxglove's registry (see 7. above). The
    registry is that of the foxglove module the recorder imported (``sys.modules``: this module imports no
    writer, so that the log reader, which uses it too, never does)."""
    registry = getattr(sys.modules.get("foxglove.channel"), "_channels_by_id", {})
    for channel in channels:
        with contextlib.suppress(Exception):
            channel.close()
        with contextlib.suppress(Exception):
            registry.pop(channel.id(), None)
    channels.clear()
