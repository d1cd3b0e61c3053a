"""Every bad scenario input gets a list of problems, each with the file and key that hold the bad value — never
a traceback — and validation refuses what the run would fail on later (issue 13's classes, one test each)."""

from __future__ import annotations

from pathlib import Path

import pytest

from orchestrator.compose import parse_override
from orchestrator.errors import ScenarioError, SweepError
from orchestrator.scenario import load_scenario
from orchestrator.sweep.plan import make_plan
from orchestrator.validation import NAME_MAX_BYTES

GOOD = """\
[simulation]
name = "osc"
epoch = "2010-03-01T00:00:00Z"
stop = 1.0
step = 0.1

[fmus.a]
fmu = "{fmu}"
[fmus.a.parameters]
x0 = 1.0

[fmus.b]
fmu = "{fmu}"

[[connections]]
from = "b.y"
to = "a.u"
"""


@pytest.fixture
def write(tmp_path, linear_fmu):
    """``write(text, name)``: a scenario file (``{fmu}`` = the linear test FMU) in tmp_path."""

    def make(text: str = GOOD, name: str = "s.toml") -> Path:
        path = tmp_path / name
        path.write_text(text.replace("{fmu}", str(linear_fmu)))
        return path

    return make


def problems(path: Path, overrides=None) -> list[tuple[str, str, str]]:
    """(file, key, message) of every problem; fails the test on any other exception."""
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path, overrides)
    return [(p.file, p.key, p.message) for p in caught.value.problems]


def has(found, file, key, text) -> bool:
    return any(f == str(file) and k == key and text in m for f, k, m in found)


# ----------------------------------------------------------------------------------------------- files
def test_a_file_that_is_not_utf8_is_a_problem_of_that_file(write, tmp_path):
    path = write()
    path.write_bytes(path.read_bytes().replace(b'"osc"', b'"\xe9t\xe9"'))  # Latin-1 é
    assert problems(path) == [(str(path), "(file)", "not UTF-8 text: byte 0xe9 at offset 21 (line 2); TOML "
                                                    "files are UTF-8 (save it as UTF-8)")]
    garbage = tmp_path / "garbage.bin"
    garbage.write_bytes(bytes(range(256)) * 4)
    child = write(GOOD + 'include = ["garbage.bin"]\n'.replace("include", "\ninclude"), "child.toml")
    child.write_text('include = ["garbage.bin"]\n' + child.read_text())
    assert any(f == str(garbage) and "not UTF-8 text: byte 0x80" in m for f, _, m in problems(child))


@pytest.mark.parametrize("name, expected", [
    ("sub", "base: names a folder, not a TOML file: sub"),
    ("bad\\u0000name.toml", "base: cannot be used as a file name (embedded null byte)"),
    ("x" * 300 + ".toml", "base: cannot be read (File name too long)"),
    ("missing.toml", "base: file not found: missing.toml"),
    ("", "base: must be a file name (a non-empty string)"),
])
def test_a_base_that_names_no_readable_file_is_a_problem_of_the_naming_file(write, tmp_path, name, expected):
    (tmp_path / "sub").mkdir()
    path = write(f'base = "{name}"\n' + GOOD)
    assert [f"{k}: {m}" for f, k, m in problems(path) if f == str(path)][0].startswith(expected)


def test_deep_nesting_is_a_problem_not_a_recursion_error(write, tmp_path):
    arrays = write(GOOD.replace("x0 = 1.0", "x0 = " + "[" * 2000 + "]" * 2000))
    assert problems(arrays)[0][1:] == ("(file)", "not readable: arrays or tables nested too deep for the TOML "
                                                 "parser (a scenario needs at most 32 levels)")
    tables = write(GOOD + "[" + ".".join(["t"] * 40) + "]\n", "tables.toml")
    assert problems(tables)[0][1:] == ("(file)", "arrays and tables nested 41 levels deep; a scenario needs at "
                                                 "most 32")  # the document, then 40 tables


def test_a_base_chain_deeper_than_32_files_is_a_problem(write, tmp_path):
    """The issue's chain of about 1 200 bases ended in a RecursionError; 200 are enough to show the limit."""
    write(GOOD, "f0.toml")
    for i in range(1, 200):
        (tmp_path / f"f{i}.toml").write_text(f'base = "f{i - 1}.toml"\n')
    found = problems(tmp_path / "f199.toml")  # f199 … f168 are 32 files; f168's base would be the 33rd
    assert found == [(str(tmp_path / "f168.toml"), "base", "base/include chain more than 32 files deep: f167.toml")]


def test_an_include_cycle_is_reported_under_the_key_that_closes_it(write, tmp_path):
    (tmp_path / "frag.toml").write_text('include = ["more.toml"]\n')
    (tmp_path / "more.toml").write_text('include = ["other.toml", "frag.toml"]\n')
    (tmp_path / "other.toml").write_text("")
    path = write('include = ["frag.toml"]\n' + GOOD)
    assert problems(path) == [(str(tmp_path / "more.toml"), "include[1]",
                               "inheritance cycle: frag.toml → more.toml → frag.toml")]


# ----------------------------------------------------------------------------------------------- types
@pytest.mark.parametrize("change, key, text", [
    ("\n[record]\nsignals = 5\n", "record.signals", "must be a list of glob patterns, got int"),
    ("\n[record]\nsignals = {a = 1}\n", "record.signals", "must be a list of glob patterns, got dict"),
    ("description = { x = 1 }", "simulation.description", "must be text, got dict"),
    ('\n[[report]]\nsignal = "a.y"\nlabel = 5\n', "report[0].label", "must be text, got int"),
    ('\n[[report]]\nsignal = "a.y"\nformat = ">100000000"\n', "report[0].format", "widths and precisions up to 100"),
])
def test_values_of_the_wrong_kind_are_problems(write, change, key, text):
    path = write(GOOD.replace("step = 0.1", f"step = 0.1\n{change}") if change.startswith("description")
                 else GOOD + change)
    assert has(problems(path), path, key, text), problems(path)


def test_fmus_that_is_not_a_table_with_connections_naming_fmus(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('fmus = 5\n[simulation]\nname = "s"\nstop = 1.0\nstep = 1.0\n'
                    '[[connections]]\nfrom = "a.y"\nto = "b.u"\n[record]\nsignals = ["a.*"]\n')
    found = problems(path)
    assert ("fmus", "no FMUs (got int): add at least one [fmus.<name>] table") in [(k, m) for _, k, m in found]
    assert has(found, path, "connections[0].from", "no FMU named 'a' in the scenario")


# ----------------------------------------------------------------------------------------------- numbers
BIG = "9" * 400


@pytest.mark.parametrize("old, new, key, text", [
    ("stop = 1.0", f"stop = {BIG}", "simulation.stop", "a whole number of 400 digits s is beyond ±1.84467e+10 s"),
    ("step = 0.1", f"step = {BIG}", "simulation.step", "is beyond ±1.84467e+10 s (584 years)"),
    ("stop = 1.0", f"stop = 1.0\nstart = -{BIG}", "simulation.start", "is beyond ±1.84467e+10 s"),
    ("stop = 1.0", "stop = 1e300", "simulation.stop", "1e+300 s is beyond"),
    ("stop = 1.0", "stop = inf", "simulation.stop", "must be a finite number of seconds, got inf"),
    ("x0 = 1.0", f"x0 = {BIG}", "fmus.a.parameters.x0", "'x0' is a 64-bit FMI Real: a whole number of 400"),
    ("x0 = 1.0", "x0 = " + "9" * 5000, "(file)", "not valid TOML: Exceeds the limit (4300 digits)"),
    ("x0 = 1.0", 'x0 = 1.0\nlabel_text = "a\\u0000b"', "fmus.a.parameters.label_text", "has no variable"),
])
def test_numbers_beyond_range_are_problems(write, old, new, key, text):
    path = write(GOOD.replace(old, new))
    assert has(problems(path), path, key, text), problems(path)


def test_an_event_time_and_an_override_beyond_range_are_problems(write):
    path = write(GOOD + f'\n[[events]]\nat = {BIG}\nset = {{ "a.b_per_s" = 2.0 }}\n')
    assert has(problems(path), path, "events[0].at", "is beyond ±1.84467e+10 s")
    found = problems(write(), dict([parse_override(f"a.x0={BIG}")]))
    assert ("(command line)", "--set a.x0", "'x0' is a 64-bit FMI Real: a whole number of 400 digits is "
                                            "beyond its range") in found


@pytest.mark.parametrize("epoch", ['"0001-01-01T00:00:00+05:00"', "0001-01-01T00:00:00+05:00",
                                   '"9999-12-31T23:00:00-05:00"'])
def test_an_epoch_whose_utc_offset_leaves_the_calendar_is_a_problem(write, epoch):
    path = write(GOOD.replace('"2010-03-01T00:00:00Z"', epoch))
    assert has(problems(path), path, "simulation.epoch", "lies outside the calendar (years 1 to 9999) in UTC")


# ----------------------------------------------------------------------------------------------- places
def test_a_problem_in_a_base_file_is_reported_against_the_base_file(write, tmp_path):
    base = write(GOOD.replace("step = 0.1", "step = -0.1"), "base.toml")
    child = write('base = "base.toml"\n[simulation]\nname = "child"\n', "child.toml")
    assert problems(child) == [(str(base), "simulation.step", "must be positive, got -0.1")]


def test_problems_in_include_fragments_are_reported_against_the_fragment_and_its_own_key(write, tmp_path):
    (tmp_path / "extra.toml").write_text('[fmus.a.parameters]\nb_per_s = "one"\n\n[[connections]]\nfrom = "a.y"\n'
                                         'to = "b.nope"\n')
    child = write('include = ["extra.toml"]\n' + GOOD + '\n[[connections]]\nfrom = "a.u"\nto = "b.u"\n')
    found = problems(child)
    extra = str(tmp_path / "extra.toml")
    assert (extra, "fmus.a.parameters.b_per_s", "'b_per_s' is Real, got str 'one'") in found
    assert (extra, "connections[0].to", "FMU 'b' (ScTestLinear) has no variable 'nope'") in found
    # the child's second connection is connections[2] of the merged list, its own connections[1]
    assert (str(child), "connections[1].from", "'a.u' is a input, not an output") in found


def test_a_bad_override_is_reported_against_the_command_line(write):
    found = problems(write(), {"a.x0": "fast", "simulation.step": -1.0, "simulation.nope": 1})
    assert ("(command line)", "--set a.x0", "'x0' is Real, got str 'fast'") in found
    assert ("(command line)", "--set simulation.step", "must be positive, got -1.0") in found
    assert has(found, "(command line)", "--set simulation.nope", "unknown key")


# ----------------------------------------------------------------------------------------------- what the run needs
@pytest.mark.parametrize("old, new, key, text", [
    ('"2010-03-01T00:00:00Z"', '"2600-01-01T00:00:00Z"', "simulation.epoch", "is after 2554-07-21T23:34:33Z"),
    ('"2010-03-01T00:00:00Z"', '"1970-01-01T00:00:00Z"\nstart = -1.0', "simulation.start",
     "the run would start 1 s before 1970-01-01"),
    ('"2010-03-01T00:00:00Z"', '"2500-01-01T00:00:00Z"', None, None),  # valid: ends long before 2554
    ("stop = 1.0", "stop = 2e9", "simulation.stop", None),  # 2010 + 63 years: valid
])
def test_log_times_must_fit_unsigned_64_bit_nanoseconds(write, old, new, key, text):
    path = write(GOOD.replace(old, new))
    if text is None:
        load_scenario(path)
        return
    assert has(problems(path), path, key, text), problems(path)


def test_a_run_ending_after_2554_is_a_problem(write):
    path = write(GOOD.replace('"2010-03-01T00:00:00Z"', '"2500-01-01T00:00:00Z"').replace("stop = 1.0",
                                                                                         "stop = 2e9"))
    assert has(problems(path), path, "simulation.stop", "the run would end after 2554-07-21T23:34:33Z")


def test_a_name_too_long_for_the_default_log_file_is_a_problem(write):
    assert NAME_MAX_BYTES == 229  # 255 − len("-20100301T000000-9999.mcap")
    load_scenario(write(GOOD.replace('"osc"', '"' + "n" * 229 + '"')))
    path = write(GOOD.replace('"osc"', '"' + "n" * 250 + '"'))
    assert has(problems(path), path, "simulation.name", "250 characters: at most 229")


def test_step_multiples_whose_schedule_period_is_too_long_are_a_problem(write):
    """lcm(1000, 1001) = 1 001 000 macro steps > model.MAX_SCHEDULE (100 000): the master would refuse."""
    from orchestrator.model import MAX_SCHEDULE

    text = GOOD.replace("stop = 1.0", "stop = 100100.0").replace("x0 = 1.0", "x0 = 1.0\n")
    text = text.replace('[fmus.b]\nfmu = "{fmu}"', '[fmus.b]\nfmu = "{fmu}"\nstep_multiple = 1001')
    text = text.replace('[fmus.a]\nfmu = "{fmu}"', '[fmus.a]\nfmu = "{fmu}"\nstep_multiple = 1000')
    path = write(text)
    assert has(problems(path), path, "fmus.b.step_multiple",
               f"the step multiples (a 1000, b 1001) repeat only every 1001000 steps (their least common "
               f"multiple); the master schedules at most {MAX_SCHEDULE}")


@pytest.mark.parametrize("size, ok", [(1024, True), (64 * 2**20, True), (1023, False), (2**40, False)])
def test_the_chunk_size_must_be_one_the_writer_can_buffer(write, size, ok):
    path = write(GOOD + f"\n[record]\nchunk_size_bytes = {size}\n")
    if ok:
        assert load_scenario(path).record.chunk_size_bytes == size
    else:
        assert has(problems(path), path, "record.chunk_size_bytes", "must be a whole number from 1024 to 67108864")


def test_an_fmu_named_after_a_topic_the_run_writes_is_a_problem(write):
    path = write(GOOD.replace("[fmus.b]", "[fmus.events]").replace('from = "b.y"', 'from = "events.y"'))
    assert has(problems(path), path, "fmus.events", "'events' is reserved: the run writes its own topic /events")


def test_a_string_with_a_nul_character_is_a_problem(tmp_path):
    path = tmp_path / "tether.toml"
    path.write_text('[simulation]\nname = "t"\nstop = 1.0\nstep = 1.0\n[fmus.tether]\nfmu = "tether"\n'
                    '[fmus.tether.parameters]\nscheme = "EA\\u0000ED"\n')
    assert has(problems(path), path, "fmus.tether.parameters.scheme", "which ends at a NUL character")


def test_a_case_id_that_would_leave_the_sweep_folder_is_a_problem(write, tmp_path):
    cases = tmp_path / "cases.csv"
    cases.write_text("case,a.x0\nok,1\n../../escape,2\n")
    with pytest.raises(SweepError) as caught:
        make_plan(write(), cases_file=cases, output_dir=tmp_path / "out")
    assert [(p.key, p.message[:31]) for p in caught.value.problems] == [("row 2: case",
                                                                          "case id '../../escape' must be ")]
    cases.write_bytes(b"case,a.x0\n\xe9,1\n")
    with pytest.raises(SweepError, match="not UTF-8 text"):
        make_plan(write(), cases_file=cases, output_dir=tmp_path / "out")
