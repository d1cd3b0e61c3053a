"""What ``run`` (and every command that takes a scenario) does with a path that is no scenario file: an SSP
package folder or a bare .ssd is run (tests/other_tools/test_import_ssp.py), a folder without a system
structure and an FMU are refused in one line saying what is expected; and the speed of a run reads as a number
of times real time also when the run is slower than the clock."""

from __future__ import annotations

import pytest

from orchestrator.cli import main
from orchestrator.summarytext import real_time

EXPECTED = ("expected a scenario file (.toml), an SSP package (.ssp), a folder holding SystemStructure.ssd, or a "
            "system structure (.ssd)")


@pytest.mark.parametrize("command", ["run", "validate", "export-ssp"])
def test_a_folder_without_a_system_structure_is_refused_in_one_line(tmp_path, capsys, command):
    (tmp_path / "notes.txt").write_text("not a scenario")
    assert main([command, str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert err == f"spacecosim {command}: error: {tmp_path} is a folder without SystemStructure.ssd: {EXPECTED}\n"


def test_an_fmu_given_as_the_scenario_is_refused_in_one_line(capsys, linear_fmu):
    assert main(["run", str(linear_fmu)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is an FMU, not a scenario" in err and f'fmu = "{linear_fmu}"' in err


@pytest.mark.parametrize(("speed", "text"), [
    (13_593.4, " (13,593× real time)"), (100.0, " (100× real time)"), (42.17, " (42.2× real time)"),
    (0.4, " (0.4× real time)"), (0.01234, " (0.0123× real time)"), (0.0, ""), (float("inf"), "")])
def test_the_speed_line_gives_slower_than_real_time_runs_their_factor(speed, text):
    """Simulated seconds per wall second: whole from 100 up, else 3 significant digits; nothing when the wall
    time was too short to measure (speed 0 or infinite)."""
    assert real_time(speed) == text
