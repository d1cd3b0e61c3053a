"""The default hosting policy ``isolation = "auto"`` (orchestrator/hosting.py): the project's built-in FMUs in the
master, every FMU from outside the project, or that needs a worker's powers, in a worker.

The plans are computed from loaded scenarios (validation reads model descriptions only: no FMU is loaded in the
pytest process); what a plan makes of a slave is checked with ``make_slave`` on the linear test FMU, and the
one test that loads built-in FMUs runs in a subprocess (built physics FMUs never load in pytest,
tests/helpers.py). The fault containment of FMUs in workers is tests/orchestrator/test_isolation.py's.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers import REPO_ROOT, run_python

from orchestrator.cli import main
from orchestrator.hosting import plan_hosting, scenario_hosting
from orchestrator.model import DEFAULT_ISOLATION
from orchestrator.scenario import load_scenario
from orchestrator.slaves import FmuSlave, IsolatedSlave, make_slave
from orchestrator.ssp import export_ssp
from orchestrator.ssp_import import load_ssp

SHIPPED = sorted((REPO_ROOT / "scenarios").glob("*.toml"))
TWO = """\
[simulation]
name = "two"
stop = 10.0
step = 1.0
{simulation}

[fmus.first]
fmu = "{first}"
{first_keys}

[fmus.second]
fmu = "{second}"
{second_keys}
"""


def _two(tmp_path: Path, first: str, second: str, *, simulation: str = "", first_keys: str = "",
         second_keys: str = "") -> Path:
    path = tmp_path / "two.toml"
    path.write_text(TWO.format(first=first, second=second, simulation=simulation, first_keys=first_keys,
                               second_keys=second_keys))
    return path


def _where(scenario, **kwargs) -> dict[str, str]:
    return {name: hosting.isolation for name, hosting in plan_hosting(scenario.simulation, scenario.fmus,
                                                                       **kwargs).items()}


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_the_shipped_scenarios_run_their_built_in_fmus_in_the_master_by_default(path, built_fmu):
    for name in ("tether", "tps", "radiation", "helio"):
        built_fmu(name)
    scenario = load_scenario(path)
    assert scenario.simulation.isolation == DEFAULT_ISOLATION == "auto"
    plan = scenario_hosting(scenario)
    assert set(plan) == set(scenario.fmus) and {h.isolation for h in plan.values()} == {"none"}
    assert all(h.reason.startswith(f"built-in FMU '{h.builtin}'") for h in plan.values())


def test_an_fmu_given_by_path_is_in_a_worker(tmp_path, linear_fmu, built_fmu):
    built_fmu("tps")
    scenario = load_scenario(_two(tmp_path, "tps", str(linear_fmu)))
    plan = scenario_hosting(scenario)
    assert (plan["first"].isolation, plan["second"].isolation) == ("none", "process")
    assert plan["second"].reason.startswith("given by path")
    assert plan["second"].builtin is None
    # a built-in FMU's own build named by its path is an FMU given by path: the policy trusts names, not files
    by_path = load_scenario(_two(tmp_path, str(built_fmu("tps")), str(linear_fmu)))
    assert _where(by_path) == {"first": "process", "second": "process"}


def test_step_timeout_python_and_an_fmus_own_isolation_put_it_in_a_worker(tmp_path, built_fmu):
    for name in ("tps", "radiation"):
        built_fmu(name)
    run_limit = load_scenario(_two(tmp_path, "tps", "radiation", simulation="step_timeout = 30"))
    assert _where(run_limit) == {"first": "process", "second": "process"}
    assert all(h.step_timeout_s == 30.0 and "only a worker can be stopped in time" in h.reason
               for h in scenario_hosting(run_limit).values())
    own_limit = load_scenario(_two(tmp_path, "tps", "radiation", second_keys="step_timeout = 5"))
    assert _where(own_limit) == {"first": "none", "second": "process"}
    assert scenario_hosting(own_limit)["second"].step_timeout_s == 5.0
    marked = load_scenario(_two(tmp_path, "tps", "radiation", first_keys='isolation = "process"'))
    assert _where(marked) == {"first": "process", "second": "none"}
    assert scenario_hosting(marked)["first"].reason == 'fmus.first.isolation = "process"'
    other = load_scenario(_two(tmp_path, "tps", "radiation", second_keys='python = "python3"'))
    assert _where(other) == {"first": "none", "second": "process"}
    assert scenario_hosting(other)["second"].python is not None


def test_the_runs_isolation_overrides_the_policy_and_an_fmus_own_overrides_the_run(tmp_path, linear_fmu, built_fmu):
    built_fmu("tps")
    path = _two(tmp_path, "tps", str(linear_fmu))
    assert _where(load_scenario(path, {"simulation.isolation": "process"})) == {"first": "process",
                                                                                "second": "process"}
    assert _where(load_scenario(path, {"simulation.isolation": "none"})) == {"first": "none", "second": "none"}
    inline = load_scenario(_two(tmp_path, "tps", str(linear_fmu), second_keys='isolation = "none"'))
    assert _where(inline) == {"first": "none", "second": "none"}


@pytest.mark.parametrize("second", ["tps", "tps@fmi2"])
def test_a_second_instance_of_a_built_in_fmu_is_in_the_master_too(tmp_path, built_fmu, second):
    """The built-in FMUs are re-entrant (docs/architecture.md, "FMUs"): every
    instance of one is hosted in the master, "tps@fmi2" (the same FMU as "tps") too."""
    built_fmu("tps")
    scenario = load_scenario(_two(tmp_path, "tps", second))
    assert _where(scenario) == {"first": "none", "second": "none"}
    assert scenario_hosting(scenario)["second"].reason.startswith("built-in FMU 'tps'")


def test_the_fmus_of_an_ssp_package_are_in_workers(tmp_path, built_fmu):
    """An SSP package's FMUs come from outside the scenario (its resources), even the built-in FMUs' builds."""
    for name in ("tether", "tps", "radiation"):
        built_fmu(name)
    package = export_ssp(load_scenario(REPO_ROOT / "scenarios" / "rlv_release_entry.toml"), tmp_path / "demo.ssp")
    scenario, _ = load_ssp(package.path)
    plan = scenario_hosting(scenario)
    assert len(plan) == 3 and {h.isolation for h in plan.values()} == {"process"}
    assert all(h.reason.startswith("given by path") for h in plan.values())


def test_make_slave_hosts_as_the_plan_says(tmp_path, linear_fmu):
    scenario = load_scenario(_two(tmp_path, str(linear_fmu), str(linear_fmu), second_keys='isolation = "none"'))
    plan = scenario_hosting(scenario)
    slaves = {name: make_slave(scenario.fmus[name], scenario.simulation, hosting=plan[name]) for name in plan}
    try:
        assert type(slaves["first"]) is IsolatedSlave and type(slaves["second"]) is FmuSlave
        alone = make_slave(scenario.fmus["first"], scenario.simulation)  # no plan: that of the FMU alone
        alone.close()
        assert type(alone) is IsolatedSlave
    finally:
        for slave in slaves.values():
            slave.close()


def test_validate_prints_how_each_fmu_is_hosted_and_why(tmp_path, linear_fmu, built_fmu, capsys):
    built_fmu("tps")
    path = _two(tmp_path, "tps", str(linear_fmu))
    assert main(["validate", str(path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith(f"{path}: valid — 2 FMU(s)")
    assert lines[1] == ("  first: in the master (built-in FMU 'tps': the project's own Python code, its failures "
                        "are FMI errors)")
    assert lines[2] == ("  second: in a worker (given by path: an FMU from outside the project, possibly native "
                        "code, is contained)")


TWICE = """
[fmus.tps_again]
fmu = "tps"
[fmus.tps_again.parameters]
nose_radius_m = 0.6
acreage_heating_fraction = 0.3
tps_area_ft2 = 1000.0

[fmus.radiation_again]
fmu = "radiation@fmi3"
step_multiple = 30
[fmus.radiation_again.parameters]
spe_onset_day = -1.0

[[connections]]
from = "tether.rlv_altitude_km"
to = "tps_again.altitude_km"

[[connections]]
from = "tether.rlv_speed_m_per_s"
to = "tps_again.speed_m_per_s"

[[connections]]
from = "tether.solar_distance_au"
to = "radiation_again.solar_distance_au"
"""  # a second TPS and radiation (its FMI 3.0 build) on the demo's tether, with the demo's own keys


@pytest.mark.slow  # three runs to 600 s in one master, the same three with the FMUs in workers: 4–6 s
def test_built_in_fmus_hosted_again_and_twice_in_one_master_give_the_numbers_of_workers(tmp_path):
    """One process (the Python API): a run of the demo's FMUs up to 600 s, the same run again (every FMU loaded,
    freed and loaded again in the master), and a scenario with two instances of each built-in FMU in the master
    at once give the outputs of the same runs with every FMU in a worker — exactly (the same code on the same
    inputs; docs/orchestrator.md, "Hosting")."""
    demo = (REPO_ROOT / "scenarios" / "rlv_release_entry.toml").read_text()
    twice = tmp_path / "twice.toml"
    twice.write_text(demo + TWICE)
    done = run_python(f"""
        import json
        from orchestrator.execution import run_scenario
        from orchestrator.scenario import load_scenario

        def outputs(path, isolation):
            scenario = load_scenario(path, {{"simulation.stop": 600.0, "simulation.isolation": isolation}})
            run = run_scenario(scenario, record=False)
            return [{{name: fmu["hosting"] for name, fmu in run.fmus.items()}}, run.outputs]

        demo, twice = {str(REPO_ROOT / "scenarios" / "rlv_release_entry.toml")!r}, {str(twice)!r}
        print(json.dumps([outputs(demo, "auto"), outputs(demo, "auto"), outputs(twice, "auto"),
                          outputs(demo, "process"), outputs(twice, "process")]))
    """, timeout_s=300, warm=True)
    assert done.returncode == 0, done.stderr
    first, again, both, demo_in_workers, both_in_workers = json.loads(done.stdout.splitlines()[-1])
    for hostings, _ in (first, again, both):
        assert set(hostings.values()) == {"none"}
    assert len(both[0]) == 5 and set(both_in_workers[0].values()) == {"process"}
    assert first[1] == again[1] == demo_in_workers[1]
    assert both[1] == both_in_workers[1]
    for name in ("tps", "radiation"):  # the second instances see the same inputs as the first: the same outputs
        assert {k.split(".", 1)[1]: v for k, v in both[1].items() if k.startswith(f"{name}_again.")} == {
            k.split(".", 1)[1]: v for k, v in both[1].items() if k.startswith(f"{name}.")}


REFERENCES = ["tether", "tps", "tps@fmi2", "tps@fmi3", "radiation", "helio", "/opt/models/foreign.fmu", "lin.fmu"]


def test_the_policy_holds_for_any_scenario(linear_fmu, tmp_path):
    """Property-based (fixed seed), on instances made directly (no FMU is read or loaded): whatever the FMUs, their
    keys and the run's policy, an FMU's own choice wins, ``python`` means a worker, and under "auto" only built-in
    FMUs without a time limit are in the master (every instance of each)."""
    from dataclasses import replace

    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    from orchestrator.build import builtin_reference
    from orchestrator.model import FmuInstance

    base = load_scenario(_two(tmp_path, str(linear_fmu), str(linear_fmu)))
    model = base.fmus["first"].model

    @settings(max_examples=400, derandomize=True, database=None, deadline=None,
              suppress_health_check=list(HealthCheck))
    @given(st.data())
    def check(data):
        fmus = {}
        for i in range(data.draw(st.integers(1, 5))):
            fmus[f"f{i}"] = FmuInstance(f"f{i}", data.draw(st.sampled_from(REFERENCES)), model, 1, {},
                                        data.draw(st.sampled_from([None, "process", "none"])),
                                        data.draw(st.sampled_from([None, "/usr/bin/python3"])),
                                        data.draw(st.sampled_from([None, 2.0])))
        policy = data.draw(st.sampled_from(["auto", "process", "none"]))
        simulation = replace(base.simulation, isolation=policy, step_timeout_s=data.draw(st.sampled_from([None, 7.0])))
        plan = plan_hosting(simulation, fmus)
        for name, instance in fmus.items():
            hosting = plan[name]
            assert hosting.reason and hosting.isolation in ("process", "none")
            builtin = builtin_reference(instance.reference)
            if instance.isolation is not None:
                assert hosting.isolation == instance.isolation
            elif instance.python:
                assert hosting.in_worker
            elif policy != "auto":
                assert hosting.isolation == policy
            else:
                limited = instance.step_timeout_s is not None or simulation.step_timeout_s is not None
                assert hosting.in_worker == (limited or builtin is None)
            if hosting.in_worker:
                own = instance.step_timeout_s
                assert hosting.step_timeout_s == (own if own is not None else simulation.step_timeout_s)
                assert hosting.python == instance.python

    check()
