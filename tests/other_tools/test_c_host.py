"""A host with no Python in its process runs a built FMU: tests/other_tools/fmu_host.c, compiled with gcc.

The recipe of docs/other-tools.md: the pythonfmu binary does not link libpython, so the host preloads it
(``LD_PRELOAD=libpython3.11.so``) and points the embedded interpreter at the FMU's dependencies
(``PYTHONPATH`` = this venv's site-packages) and at its standard library (``PYTHONHOME`` = the prefix of
the Python that libpython belongs to: the host's executable is not Python, so the interpreter cannot find its
prefix from it). Without the preload, loading the FMU fails.
"""

from __future__ import annotations

import csv
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from orchestrator.modeldescription import read_fmu_model

SOURCE = Path(__file__).with_name("fmu_host.c")
LIBPYTHON = Path(sysconfig.get_config_var("LIBDIR") or "") / (sysconfig.get_config_var("INSTSONAME") or "")
SITE_PACKAGES = sysconfig.get_paths()["purelib"]


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    if shutil.which("gcc") is None:
        pytest.skip("gcc is not installed: cannot compile the C host")
    if not LIBPYTHON.is_file():
        pytest.skip(f"no shared libpython ({LIBPYTHON}): this Python was built without --enable-shared")
    binary = tmp_path_factory.mktemp("host") / "fmu_host"
    done = subprocess.run(["gcc", "-O2", "-Wall", "-o", str(binary), str(SOURCE), "-ldl"], capture_output=True,
                          text=True)
    assert done.returncode == 0, done.stderr
    return binary


def run_host(host: Path, fmu: Path, unzip: Path, stop: float, step: float, args: list[str],
             env: dict[str, str]) -> subprocess.CompletedProcess:
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(unzip)
    model = read_fmu_model(fmu)
    return subprocess.run([str(host), str(unzip), model.model_identifier, model.guid, str(stop), str(step), *args],
                          capture_output=True, text=True, timeout=120, env=env)


def test_radiation_fmu_in_a_c_host_matches_fmpy(host, tmp_path, built_fmu):
    fmu = built_fmu("radiation")
    variables = read_fmu_model(fmu).variables
    args = [f"r:{variables['solar_distance_au'].value_reference}=1.0",
            f"s:{variables['epoch_utc'].value_reference}=2010-08-01T21:18:00Z",
            f"o:{variables['cumulative_dose_rem'].value_reference}", f"o:{variables['mission_day'].value_reference}"]
    env = {"PATH": "/usr/bin:/bin", "LD_PRELOAD": str(LIBPYTHON), "PYTHONHOME": sys.base_prefix,
           "PYTHONPATH": SITE_PACKAGES}
    done = run_host(host, fmu, tmp_path / "radiation", 2_592_000.0, 21_600.0, args, env)
    assert done.returncode == 0, done.stderr[-3000:]
    rows = [[float(x) for x in row] for row in csv.reader(done.stdout.splitlines())]
    assert len(rows) == 121 and rows[-1][0] == 2_592_000.0 and rows[-1][2] == 30.0

    fmpy_out = tmp_path / "fmpy.csv"
    fmpy = Path(SITE_PACKAGES).parents[2] / "bin" / "fmpy"
    done = subprocess.run([str(fmpy), "simulate", str(fmu), "--stop-time", "2592000", "--output-interval", "21600",
                           "--start-values", "solar_distance_au", "1.0", "epoch_utc", "2010-08-01T21:18:00Z",
                           "--output-file", str(fmpy_out)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    expected = [float(row["cumulative_dose_rem"]) for row in csv.DictReader(fmpy_out.open())]
    assert max(abs(row[1] - e) for row, e in zip(rows, expected, strict=True)) <= 1e-12


def test_without_libpython_preloaded_the_fmu_does_not_load(host, tmp_path, built_fmu):
    fmu = built_fmu("radiation")
    done = run_host(host, fmu, tmp_path / "radiation", 21_600.0, 21_600.0, [], {"PATH": "/usr/bin:/bin"})
    assert done.returncode == 3
    assert "undefined symbol" in done.stderr and "Py" in done.stderr
