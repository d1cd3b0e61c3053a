"""The shipped scenarios give bit-identical results whatever BLAS kernel and thread count the machine has.

numpy's and scipy's OpenBLAS pick their kernel per CPU at load time; ``OPENBLAS_CORETYPE`` forces one. Each
shipped scenario runs (shortened where a full run adds nothing the short one lacks: the demo to 24 000 s, past
the cut at 2.5 orbits and into the first perigee passes below 120 km, where the entry flight, the TPS heating
and the radiation dose all act) under the machine's default kernel with 2 BLAS threads and with 1, and under
two other kernels the CPU can run, with 1 and 2 threads; a variant runs every scenario in one process. The
summaries must be equal to the bit: every result path is free of BLAS (docs/architecture.md, "Portable
numbers").

A kernel counts only when OpenBLAS really runs it: each candidate is probed (threadpoolctl reports the
kernel in use), since OpenBLAS falls back to another kernel for one the CPU lacks.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from functools import cache
from pathlib import Path

import pytest
from helpers import REPO_ROOT

CANDIDATE_KERNELS = ("Prescott", "Nehalem", "Sandybridge", "Haswell", "SkylakeX", "Zen", "Core2")
"""x86-64 kernels from SSE3 to AVX-512 (and AMD's), tried in this order; the first two distinct ones run."""
OTHER_KERNELS = 2

SHORT_CASES = {
    "table1_case": [],
    "eve2010": [],
    "eme2006": [],
    "rlv_release_entry": ["simulation.stop=24000"],
    "rlv_release_entry_adaptive": ["simulation.stop=24000"],
}
"""Every shipped scenario (test_every_shipped_scenario_is_covered keeps this complete) and its --set."""


def _kernels_in_use(env: dict[str, str]) -> tuple[str, ...]:
    code = ("import json, numpy, scipy.linalg, threadpoolctl;"
            "print(json.dumps(sorted({i.get('architecture', '?') for i in threadpoolctl.threadpool_info()"
            " if i.get('internal_api') == 'openblas'})))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    return tuple(json.loads(done.stdout)) if done.returncode == 0 else ()


@cache
def _variants() -> tuple[tuple[str, dict[str, str]], ...]:
    """(label, environment) of the default and of each other kernel the CPU really runs, threads alternating."""
    base = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE", "OPENBLAS_NUM_THREADS")}
    default = _kernels_in_use(base)
    found, seen = [("default kernel, 2 threads", {**base, "OPENBLAS_NUM_THREADS": "2"})], {default}
    for kernel in CANDIDATE_KERNELS:
        if len(found) > OTHER_KERNELS:
            break
        threads = "1" if len(found) % 2 else "2"
        env = {**base, "OPENBLAS_CORETYPE": kernel, "OPENBLAS_NUM_THREADS": threads}
        in_use = _kernels_in_use(env)
        if in_use and in_use not in seen:
            seen.add(in_use)
            found.append((f"{kernel} ({'/'.join(in_use)}), {threads} thread(s)", env))
    if len(found) > 1:  # the default kernel with one thread too
        found.append(("default kernel, 1 thread", {**base, "OPENBLAS_NUM_THREADS": "1"}))
    return tuple(found)


RUN_ALL = """
import json, sys
from orchestrator.cli import main
from orchestrator.internals import end_process

for scenario, sets, out in json.loads(sys.argv[1]):
    args = ["run", scenario, "--no-record", "-q", "--summary-json", out]
    for text in sets:
        args += ["--set", text]
    if main(args) != 0:
        print(f"{scenario}: spacecosim run failed", file=sys.stderr)
        end_process(1)
end_process(0)  # as the spacecosim command ends: a pythonfmu FMU can abort a process at its normal exit
"""
"""Every shipped scenario run in one process by the CLI's own code (one interpreter, one BLAS load a variant:
the kernel and thread count are chosen when the library loads; the built-in FMUs are re-entrant, so the runs
after the first are the runs a fresh process makes: tests/orchestrator/test_hosting.py)."""


def _summaries(env: dict[str, str], folder: Path) -> dict[str, dict]:
    """Per shipped scenario, under ``env``: status, message, outputs, steps and end time of its run."""
    folder.mkdir(parents=True, exist_ok=True)
    jobs = [(str(REPO_ROOT / "scenarios" / f"{name}.toml"), sets, str(folder / f"{name}.json"))
            for name, sets in SHORT_CASES.items()]
    done = subprocess.run([sys.executable, "-c", RUN_ALL, json.dumps(jobs)], capture_output=True, text=True,
                          env=env, cwd=REPO_ROOT, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    out = {}
    for name in SHORT_CASES:
        summary = json.loads((folder / f"{name}.json").read_text())
        out[name] = {key: summary[key] for key in ("status", "message", "outputs")} | {
            "steps": summary["statistics"]["steps"], "sim_end_s": summary["statistics"]["sim_end_s"]}
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory, built_fmu) -> list[tuple[str, dict[str, dict]]]:
    """(label, summaries per scenario) of each variant (``_variants``), two variants at a time."""
    for name in ("tether", "tps", "radiation", "helio"):
        built_fmu(name)
    variants = _variants()
    if len(variants) < OTHER_KERNELS + 2:
        pytest.skip(f"this CPU runs fewer than {OTHER_KERNELS} distinct OpenBLAS kernels besides its default: "
                    f"{[label for label, _ in variants]}")
    folder = tmp_path_factory.mktemp("portable")
    with ThreadPoolExecutor(max_workers=2) as pool:
        summaries = list(pool.map(lambda item: _summaries(item[1][1], folder / str(item[0])), enumerate(variants)))
    return [(label, summary) for (label, _), summary in zip(variants, summaries, strict=True)]


def test_every_shipped_scenario_is_covered():
    assert sorted(SHORT_CASES) == sorted(p.stem for p in (REPO_ROOT / "scenarios").glob("*.toml"))


@pytest.mark.parametrize("scenario", sorted(SHORT_CASES))
def test_same_bits_under_every_blas_kernel_and_thread_count(scenario, runs):
    (_, first), *others = runs
    reference = first[scenario]
    for label, summaries in others:
        summary = summaries[scenario]
        ours = reference["outputs"]
        differing = sorted(key for key, value in ours.items()
                           if summary["outputs"].get(key) != value and value == value)  # NaN == NaN
        assert not differing, f"{scenario} under {label}: outputs differ from the default kernel's: {differing}"
        assert {k: v for k, v in summary.items() if k != "outputs"} == \
               {k: v for k, v in reference.items() if k != "outputs"}, label
