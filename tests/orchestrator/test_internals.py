"""What orchestrator/internals.py relies on in fmpy and multiprocessing is still there (fails loudly on an upgrade).

Each test names the library behaviour the master depends on; when a pinned version changes it, the test that
fails says which fence to revisit.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import multiprocessing.spawn
import os
import subprocess
import sys
import textwrap
import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from helpers import REPO_ROOT, run_python
from packaging.requirements import Requirement

from orchestrator import internals

STEPPING_CALLS = ("fmi2DoStep", "fmi2GetBooleanStatus",
                  *(f"fmi2{way}{kind}" for way in ("Get", "Set") for kind in ("Real", "Integer", "Boolean", "String")))


def pinned(package: str) -> Requirement:
    document = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())
    return next(Requirement(text) for text in document["project"]["dependencies"]
                if Requirement(text).name == package)


@pytest.mark.parametrize("package", ["fmpy", "pythonfmu"])
def test_the_installed_library_is_the_pinned_one(package):
    requirement = pinned(package)
    assert requirement.specifier.contains(metadata.version(package)), (
        f"{package} {metadata.version(package)} is outside the pinned {requirement}: re-check internals.py")


def test_fmpy_keeps_the_loaded_fmi_functions_in_its_private_table(linear_fmu, tmp_path):
    """FMU2Slave._functions maps FMI names to ctypes functions whose addresses the stepping loop calls."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    description = read_model_description(str(linear_fmu))
    unzipped = extract(str(linear_fmu), unzipdir=str(tmp_path / "lin"))
    fmu = FMU2Slave(guid=description.guid, unzipDirectory=unzipped,
                    modelIdentifier=description.coSimulation.modelIdentifier, instanceName="fence")
    internals.note_fmu_loaded()
    fmu.instantiate()
    try:
        functions = internals.fmpy_functions(fmu)
        for name in STEPPING_CALLS:
            assert ctypes.cast(functions[name], ctypes.c_void_p).value, name
    finally:
        fmu.fmi2FreeInstance(fmu.component)  # not fmu.freeInstance(): it unloads the library (docs/architecture.md)


def test_the_child_start_patch_drops_the_parents_main_and_restores_everything():
    original = multiprocessing.spawn.get_preparation_data
    plain = original("probe")
    assert isinstance(plain, dict) and "sys_path" in plain  # the data multiprocessing hands a child
    with internals.starting_child_process():
        patched = multiprocessing.spawn.get_preparation_data("probe")
        assert "init_main_from_name" not in patched and "init_main_from_path" not in patched
    assert multiprocessing.spawn.get_preparation_data is original
    assert isinstance(multiprocessing.current_process()._config, dict)  # where the daemon flag lives


def test_the_daemon_flag_is_lifted_only_while_a_child_starts():
    me = multiprocessing.current_process()
    me._config["daemon"] = True
    try:
        with internals.starting_child_process():
            assert me._config["daemon"] is False
        assert me._config["daemon"] is True
    finally:
        me._config.pop("daemon")


@pytest.mark.parametrize("loaded", [True, False])
def test_a_process_ends_with_its_code_and_its_output_flushed(loaded):
    done = run_python(f"""
        import sys
        from orchestrator import internals
        if {loaded}:
            internals.note_fmu_loaded()
        print("written before the end", end="")
        sys.stderr.write("and to stderr")
        internals.end_process(3)
        print("never")
    """)
    assert (done.returncode, done.stdout, done.stderr) == (3, "written before the end", "and to stderr")


def test_a_fork_server_child_holds_the_servers_liveness_pipe_and_forget_closes_it(tmp_path):
    """multiprocessing's fork server ends at end of file on its liveness pipe, whose write end each child it
    forks inherits (``_forkserver._forkserver_alive_fd``): the fence of ``forget_fork_server``."""
    (tmp_path / "forked_probe.py").write_text(textwrap.dedent("""
        import os

        def child(conn):
            import multiprocessing.forkserver as forkserver
            from orchestrator import internals
            fd = forkserver._forkserver._forkserver_alive_fd
            held = fd is not None and os.fstat(fd) is not None
            internals.forget_fork_server()
            try:
                os.fstat(fd)
                closed = False
            except OSError:
                closed = True
            conn.send((held, closed, forkserver._forkserver._forkserver_alive_fd))
    """))
    done = run_python(f"""
        import multiprocessing, sys
        sys.path.insert(0, {str(tmp_path)!r})
        import forked_probe

        ctx = multiprocessing.get_context("forkserver")
        receiver, sender = ctx.Pipe(duplex=False)
        process = ctx.Process(target=forked_probe.child, args=(sender,))
        process.start()
        sender.close()
        print(receiver.recv())
        process.join()
    """, timeout_s=120, env={"PYTHONPATH": f"{tmp_path}:{REPO_ROOT}"})
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "(True, True, None)"


def test_reading_a_log_leaves_no_generated_decoder_module_behind_however_the_process_ends(oscillator, tmp_path):
    """genpy (mcap-ros1-support) writes each ROS 1 decoder as a module into a new ``genpy_*`` temporary folder
    and removes it only at exit through ``atexit``: a process that ended with ``os._exit`` (after loading an FMU:
    ``end_process``) left one folder per schema behind. Both ways of ending now leave none, and say nothing."""
    logs = tmp_path / "logs"
    read = """
        import sys
        from orchestrator import internals
        from orchestrator.replay.reader import open_log
        log = open_log(LOG)
        print(sum(1 for _ in log.messages()), [p for p in sys.path if "genpy_" in p])
        internals.end_process(0)  # os._exit after an FMU was loaded here, else sys.exit (atexit runs)
    """
    runs = {"os._exit": "from orchestrator.execution import run_scenario\n"  # loads the FMUs in this process
                        "from orchestrator.scenario import load_scenario\n"
                        f"LOG = run_scenario(load_scenario({str(oscillator(stop=0.05))!r}), "
                        f"output_dir={str(logs)!r}).log_path\n",
            "sys.exit": f"import glob\nLOG = glob.glob({str(logs / '*.mcap')!r})[0]\n"}  # no FMU: Python's exit
    for ending, first in runs.items():
        folder = tmp_path / f"tmp-{ending}"
        folder.mkdir()
        done = subprocess.run([sys.executable, "-c", first + textwrap.dedent(read)], capture_output=True, text=True,
                              env={**os.environ, "TMPDIR": str(folder)}, timeout=120)
        assert done.returncode == 0 and done.stderr == "", (ending, done.stderr)
        count, generated_on_path = done.stdout.split()
        assert int(count) > 0 and generated_on_path == "[]", (ending, done.stdout)
        assert [p.name for p in folder.iterdir() if p.name.startswith("genpy_")] == [], ending


def test_a_finished_log_leaves_none_of_its_channels_in_foxgloves_registry(tmp_path):
    """foxglove keeps every Channel in a module-level dict that close() does not empty (internals.py, 7.); a
    closed recorder takes its own out: a process that records run after run (a sweep's reused case process, a
    notebook) does not accumulate them."""
    import foxglove.channel

    from orchestrator.recorder import McapRecorder

    registry = foxglove.channel._channels_by_id
    before = set(registry)
    with McapRecorder(tmp_path / "a.mcap", 0):
        assert len(set(registry) - before) == 1  # its /events channel, registered by foxglove
    assert set(registry) == before


@pytest.mark.parametrize("long", [False, True])
def test_the_fork_servers_socket_folder_fits_a_unix_socket_path_whatever_tmpdir_is(long):
    """multiprocessing's fork server listens on a socket in its temporary folder; under a TMPDIR of 100 bytes the
    path passes Linux's 107 and every case of a sweep failed ("AF_UNIX path too long"). The folder then goes to
    /tmp (internals.py, 2.); under a short TMPDIR it stays there, as multiprocessing makes it."""
    import shutil
    import tempfile

    short = Path(tempfile.mkdtemp(prefix="sc-", dir="/tmp"))  # 13 bytes
    tmpdir = short / ("t" * (100 - len(str(short)) - 1)) if long else short
    tmpdir.mkdir(exist_ok=True)
    code = ("import multiprocessing.forkserver as f, multiprocessing.util as u; from orchestrator import internals;"
            "internals.short_socket_folder(); f.ensure_running(); print(u.get_temp_dir())")
    try:
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO_ROOT,
                              timeout=60, env={**os.environ, "TMPDIR": str(tmpdir)})
    finally:
        shutil.rmtree(short, ignore_errors=True)
    assert done.returncode == 0, done.stderr  # the fork server started: its socket was bound
    folder = done.stdout.strip()
    assert len(str(tmpdir)) == (100 if long else len(str(short)))
    assert os.path.dirname(folder) == ("/tmp" if long else str(tmpdir)), folder
    assert not os.path.exists(folder)  # removed at the process's end, as multiprocessing's own
