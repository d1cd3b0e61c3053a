"""Run a scenario or an SSP package with the Open Simulation Platform's libcosim (``libcosimpy``).

Used by the tests as a script in a fresh process (pythonfmu FMUs share the host's interpreter)::

    python libcosim_run.py (--scenario FILE [--set KEY=VALUE]... | --ssp FILE | --fmu FILE) --stop S --step S
                           --signals fmu.var ... -o OUT.json

``--scenario`` builds the execution through libcosim's API (slaves, typed initial values, connections; a
fixed-step algorithm, which libcosim runs Jacobi-like: every slave steps from t_k with inputs of t_k, then
outputs are transferred). libcosimc has no call for per-slave step multiples, so those scenarios go through
``--ssp``, whose ``osp:StepSizeHint`` libcosim's SSP loader turns into a decimation factor. ``--fmu`` runs one FMU
(a container from ``spacecosim export-fmu``) as the only slave, named ``fmu``: its signals are ``fmu.<variable>``.
The output is JSON: ``{"time_s": [t_1, ...], "<fmu>.<var>": [...]}``, Real signals after every step.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from libcosimpy.CosimEnums import CosimVariableType
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave

REAL = CosimVariableType.REAL.value


def execution_from_scenario(path: Path, overrides: dict) -> tuple[CosimExecution, int, int]:
    """The scenario as a libcosim execution; returns it with the step and stop in nanoseconds."""
    from orchestrator.scenario import load_scenario

    scenario = load_scenario(path, overrides)
    sim = scenario.simulation
    if any(i.step_multiple != 1 for i in scenario.fmus.values()):
        raise SystemExit("libcosimc has no per-slave step multiple: export the scenario as SSP instead")
    execution = CosimExecution.from_step_size(sim.step_ns)
    index = {}
    for name, instance in scenario.fmus.items():
        index[name] = execution.add_local_slave(CosimLocalSlave(str(instance.model.path), name))
        for pname, value in instance.parameters.items():
            variable = instance.model.variables[pname]
            setter = {"Real": execution.real_initial_value, "Integer": execution.integer_initial_value,
                      "Boolean": execution.boolean_initial_value, "String": execution.string_initial_value}
            setter[variable.type](index[name], variable.value_reference, value)
    for c in scenario.connections:
        source = scenario.fmus[c.source.fmu].model.variables[c.source.variable]
        target = scenario.fmus[c.target.fmu].model.variables[c.target.variable]
        connect = {"Real": execution.connect_real_variables, "Integer": execution.connect_integer_variables,
                   "Boolean": execution.connect_boolean_variables, "String": execution.connect_string_variables}
        connect[source.type](index[c.source.fmu], source.value_reference, index[c.target.fmu],
                             target.value_reference)
    return execution, sim.step_ns, sim.stop_ns


def record(execution: CosimExecution, step_ns: int, stop_ns: int, signals: list[str]) -> dict[str, list]:
    """Step to ``stop_ns`` one step at a time; the signals' values after every step."""
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    slaves = {info.name.decode(): info.index for info in execution.slave_infos()}
    wanted: dict[int, tuple[list[str], list[int]]] = {}
    for signal in signals:
        fmu, variable = signal.split(".", 1)
        refs = {v.name.decode(): v.reference for v in execution.slave_variables(slaves[fmu]) if v.type == REAL}
        names, references = wanted.setdefault(slaves[fmu], ([], []))
        names.append(signal)
        references.append(refs[variable])
    series: dict[str, list] = {"time_s": [], **{s: [] for s in signals}}
    for k in range(1, stop_ns // step_ns + 1):
        if not execution.step(1):
            from libcosimpy._internal import get_last_error_message

            raise SystemExit(f"libcosim step {k} failed: {get_last_error_message()}")
        series["time_s"].append(k * step_ns / 1e9)
        for index, (names, references) in wanted.items():
            for name, value in zip(names, observer.last_real_values(index, references), strict=True):
                series[name].append(value)
    return series


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--scenario", type=Path)
    source.add_argument("--ssp", type=Path)
    source.add_argument("--fmu", type=Path)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--stop", type=float, required=True)
    parser.add_argument("--step", type=float, required=True)
    parser.add_argument("--signals", nargs="+", required=True)
    parser.add_argument("-o", "--output", type=Path, required=True)
    args = parser.parse_args(argv)
    log_output_level(CosimLogLevel.ERROR)
    step_ns, stop_ns = round(args.step * 1e9), round(args.stop * 1e9)
    if args.scenario is not None:
        from orchestrator.compose import parse_override

        execution, step_ns, stop_ns = execution_from_scenario(
            args.scenario, dict(parse_override(o) for o in args.overrides))
    elif args.fmu is not None:
        execution = CosimExecution.from_step_size(step_ns)
        execution.add_local_slave(CosimLocalSlave(str(args.fmu), "fmu"))
    else:
        execution = CosimExecution.from_ssp_file(str(args.ssp))  # step and parameters from the package
    args.output.write_text(json.dumps(record(execution, step_ns, stop_ns, args.signals)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
