"""The built-in FMUs loaded again and again into one Python process, as a notebook user of fmpy would.

Run by test_one_process.py in a fresh interpreter (``python one_process.py BUILD_DIR OUT.json``): never import
it into the pytest process, whose interpreter the FMUs' Python would share. It records, as JSON:

- ``"sequence"``: ``fmpy.simulate_fmu`` of the four FMI 2.0 builds in a row, the four again, then the four FMI 3.0
  builds (each after its FMI 2.0 twin) and those again: each run's outputs (``simulate_fmu`` extracts every FMU
  into a fresh temporary folder and deletes it afterwards, which is what used to break the second run);
- ``"side_by_side"``: per FMU, two parameter sets run alone (one instance each, one after the other) and then
  together (two instances of the FMU, from one extracted folder, stepped in turn), each instance's outputs.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave

ORDER = ("tether", "radiation", "tps", "helio")

# FMU -> (stop s, step s, start values): as in test_fmpy.py's stand-alone runs, shorter
RUNS = {
    "tether": (300.0, 10.0, {}),
    "radiation": (864_000.0, 21_600.0, {"solar_distance_au": 1.0, "spe_onset_day": 2.0}),
    "tps": (100.0, 1.0, {"altitude_km": 60.0, "speed_m_per_s": 6000.0}),
    "helio": (864_000.0, 21_600.0, {}),
}

# FMU -> the two parameter sets of the side-by-side runs (added to the start values above)
VARIANTS = {
    "tether": ({"payload_mass_kg": 4000.0}, {"payload_mass_kg": 2000.0, "tether_length_km": 40.0}),
    "radiation": ({"shield_areal_density_g_per_cm2": 20.0}, {"shield_areal_density_g_per_cm2": 5.0}),
    "tps": ({"nose_radius_m": 0.6}, {"nose_radius_m": 1.5, "acreage_heating_fraction": 0.5}),
    "helio": ({}, {"return_utc": "2011-09-19T18:48:00Z"}),
}


def as_lists(result) -> dict[str, list]:
    """A ``simulate_fmu`` result (a structured array) as ``{field: [values]}``."""
    return {name: result[name].tolist() for name in result.dtype.names}


def simulated(name: str, fmi: int, build_dir: Path) -> dict[str, list]:
    stop, step, starts = RUNS[name]
    path = build_dir / (f"fmi3/{name}.fmu" if fmi == 3 else f"{name}.fmu")
    return as_lists(simulate_fmu(str(path), stop_time=stop, output_interval=step, start_values=starts))


def _setter(fmu: FMU2Slave, kind: str):
    return {"Real": fmu.setReal, "Integer": fmu.setInteger, "Boolean": fmu.setBoolean, "String": fmu.setString}[kind]


def _read(fmu: FMU2Slave, outputs) -> list:
    values = []
    for kind, refs in outputs:
        got = {"Real": fmu.getReal, "Integer": fmu.getInteger, "Boolean": fmu.getBoolean,
               "String": fmu.getString}[kind](refs)
        values += [v.decode() if isinstance(v, bytes) else v for v in got]
    return values


def stepped_together(name: str, build_dir: Path, cases: list[dict]) -> list[dict[str, list]]:
    """Instances of one FMU (one per parameter set in ``cases``), from one extracted folder, stepped in turn
    with the same communication points t_k = k·step; each one's outputs after every step."""
    stop, step, starts = RUNS[name]
    path = str(build_dir / f"{name}.fmu")
    md = read_model_description(path)
    variables = {v.name: v for v in md.modelVariables}
    names = [v.name for v in md.modelVariables if v.causality == "output"]
    outputs = [(kind, refs) for kind in ("Real", "Integer", "Boolean", "String")
               if (refs := [variables[n].valueReference for n in names if variables[n].type == kind])]
    ordered = [n for kind, _ in outputs for n in names if variables[n].type == kind]
    folder = extract(path)
    instances = []
    for index, case in enumerate(cases):
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName=f"{name}{index}")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        for key, value in {**starts, **case}.items():
            _setter(fmu, variables[key].type)([variables[key].valueReference], [value])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        instances.append(fmu)
    series = [{n: [] for n in ordered} for _ in cases]
    for k in range(round(stop / step)):
        for fmu, recorded in zip(instances, series, strict=True):
            fmu.doStep(currentCommunicationPoint=k * step, communicationStepSize=step)
            for n, value in zip(ordered, _read(fmu, outputs), strict=True):
                recorded[n].append(value)
    for fmu in instances:
        fmu.terminate()
        fmu.freeInstance()
    shutil.rmtree(folder, ignore_errors=True)
    return series


def main(build_dir: Path, out: Path) -> None:
    sequence = [(name, fmi, simulated(name, fmi, build_dir)) for fmi in (2, 2, 3, 3) for name in ORDER]
    side_by_side = {}
    for name in ORDER:
        first, second = VARIANTS[name]
        alone = [stepped_together(name, build_dir, [first])[0], stepped_together(name, build_dir, [second])[0]]
        side_by_side[name] = {"alone": alone, "together": stepped_together(name, build_dir, [first, second])}
    out.write_text(json.dumps({"sequence": sequence, "side_by_side": side_by_side}))


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
