"""An FMU whose host lacks one of its requirements fails its instantiation cleanly, FMI 2.0 and 3.0 alike: an
FMI error, and a log message naming the missing package and the ``pythonfmu deploy`` command (no crash: a bare
pythonfmu3 0.3.4 FMU whose script cannot be imported takes its host down with a segmentation fault).

The host is a real virtual environment of this Python that sees this project's site-packages except pyerfa
(``erfa``), which the helio FMU imports: made once per module (``python -m venv --without-pip`` and a ``.pth``
file naming a folder of links to every distribution but that one, about a second), then fmpy simulates each
build there in a fresh process. The message is unit-tested on its own below (spacecosim_fmukit.host).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from spacecosim_fmukit.host import MissingPackageError, host_packages, missing_package_message, read_requirements

MISSING = ("erfa", "pyerfa")  # the module and the distribution left out
CLEAN_ENV = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}


@pytest.fixture(scope="module")
def host_without_erfa(tmp_path_factory) -> Path:
    """The python of a venv that has everything this project's venv has but pyerfa."""
    root = tmp_path_factory.mktemp("host")
    venv, shared = root / "venv", root / "site"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    shared.mkdir()
    for entry in Path(sysconfig.get_path("purelib")).iterdir():
        name = entry.name.lower()
        if entry.suffix == ".pth" or name.startswith(MISSING) or name.startswith("__editable__"):
            continue  # no .pth (this project's editable install among them), no erfa
        (shared / entry.name).symlink_to(entry)
    python = venv / "bin" / "python"
    purelib = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                             capture_output=True, text=True, check=True, env=CLEAN_ENV).stdout.strip()
    (Path(purelib) / "spacecosim-test-host.pth").write_text(f"{shared}\n")
    return python


SIMULATE = """
import json, sys
from fmpy import simulate_fmu
log = []
try:
    simulate_fmu(sys.argv[1], stop_time=86400.0, output_interval=21600.0, debug_logging=True,
                 logger=lambda *args: log.append(args[-1].decode()))  # FMI 2.0: 5 arguments, 3.0: 4; the message last
    outcome = "ran"
except Exception as exc:
    outcome = str(exc)
print(json.dumps({"outcome": outcome, "log": log}))
"""


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_host_without_a_requirement_gets_an_fmi_error_naming_it_and_the_deploy_command(fmi, host_without_erfa,
                                                                                          built_fmu):
    from orchestrator.build import ensure_built

    fmu = built_fmu("helio") if fmi == 2 else ensure_built("helio", fmi=3)
    probe = subprocess.run([str(host_without_erfa), "-c", "import erfa"], capture_output=True, text=True,
                           env=CLEAN_ENV)
    assert probe.returncode != 0 and "No module named 'erfa'" in probe.stderr  # the host really lacks it
    done = subprocess.run([str(host_without_erfa), "-c", SIMULATE, str(fmu)], capture_output=True, text=True,
                          timeout=120, env=CLEAN_ENV)
    assert done.returncode == 0, f"the host ended with {done.returncode}: {done.stderr[-2000:]}"
    found = json.loads(done.stdout.splitlines()[-1])
    assert found["outcome"].startswith("Failed to instantiate"), found
    message = "\n".join(found["log"])
    assert "pyerfa>=2.0,<3 (module 'erfa')" in message, message
    assert f"{host_without_erfa} -m pythonfmu deploy -f" in message, message
    assert "Traceback" not in done.stdout + done.stderr


def test_the_message_names_the_distribution_from_the_requirements_file(tmp_path):
    (tmp_path / "requirements.txt").write_text("# a comment line\nnumpy>=1.26,<3  # import numpy\n"
                                               "pyerfa>=2.0,<3  # import erfa\nplain\n")
    assert read_requirements(tmp_path) == {"numpy>=1.26,<3": ("numpy",), "pyerfa>=2.0,<3": ("erfa",), "plain": ()}
    message = missing_package_message("erfa.core", tmp_path)
    assert "lacks the package pyerfa>=2.0,<3 (module 'erfa')" in message
    assert "-m pythonfmu deploy -f <the .fmu file>" in message and "\n" not in message
    unknown = missing_package_message("other", tmp_path)  # not a requirement: every requirement is listed
    assert "the module 'other'; this FMU needs numpy>=1.26,<3, pyerfa>=2.0,<3, plain" in unknown
    assert "lacks the module 'other', which this FMU needs" in missing_package_message("other", tmp_path / "none")


def test_host_packages_turns_a_missing_module_into_the_message_and_lets_other_errors_pass(tmp_path):
    (tmp_path / "requirements.txt").write_text("pyerfa>=2.0,<3  # import erfa\n")
    facade = str(tmp_path / "x_fmu.py")
    with pytest.raises(MissingPackageError, match=r"pyerfa>=2.0,<3 \(module 'erfa'\)") as caught, \
            host_packages(facade):
        raise ModuleNotFoundError("No module named 'erfa'", name="erfa")
    assert isinstance(caught.value, ModuleNotFoundError) and caught.value.name == "erfa"
    with pytest.raises(ValueError, match="not an import"), host_packages(facade):
        raise ValueError("not an import")


@settings(max_examples=200, deadline=None)
@given(text=st.text(), module=st.text(min_size=1))
def test_any_requirements_file_and_module_name_give_one_line_and_no_exception(tmp_path_factory, text, module):
    """Whatever the FMU's requirements file holds (a foreign FMU's, damaged) and whatever name the import
    failure carries, the message is built: one line naming the module and the deploy command."""
    folder = tmp_path_factory.mktemp("req")
    (folder / "requirements.txt").write_text(text, encoding="utf-8", errors="surrogatepass")
    message = missing_package_message(module, folder)
    assert repr(module.split(".")[0]) in message and "pythonfmu deploy -f" in message and "\n" not in message
