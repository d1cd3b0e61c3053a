"""``make fuzz``: the bad-input fuzzing of issue 13 at scale, with a table of what it tried and what happened.

    python tests/fuzz/run_fuzz.py [--scenarios N] [--logs M] [--archives A] [--checkpoints C] [--outputs O]
                                  [--full-disks F] [--seed S]

Runs N mutated scenarios through the loader and M damaged logs through the reader (tests/fuzz/mutations.py),
and the edges of issue 21 (tests/fuzz/edges.py): A damaged FMUs and A damaged SSP packages, C damaged
checkpoint logs, O sets of output paths, F runs into a tiny full file system (a tmpfs; skipped, and said so,
where this machine cannot mount one) — the same strategies as the CI tests in tests/fuzz/test_fuzz.py, with
hypothesis' seeded random generation (no shrinking, no example database). It prints per kind of input how
many cases ended in each outcome, crashes included (a traceback, a valid scenario its run would fail on, a
log that lies about its messages, a checkpoint used that was never written, …). Exit code 1 when any case
crashed; each crash is printed with its input.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from collections import Counter, defaultdict
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # tests/: helpers, fuzz.mutations

from fuzz import edges  # noqa: E402
from fuzz.mutations import draw_damage, draw_scenario, load_outcome, make_logs, read_outcome  # noqa: E402
from hypothesis import HealthCheck, Phase, given, seed, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from orchestrator.build import FmuSource, build_fmu  # noqa: E402
from orchestrator.resolver import BuildingResolver  # noqa: E402


def _settings(count: int) -> settings:
    return settings(max_examples=count, database=None, deadline=None, phases=[Phase.generate],
                    suppress_health_check=list(HealthCheck))


def table(title: str, rows: dict[str, Counter], columns: list[str]) -> str:
    width = max([len(r) for r in rows] + [len(title)])
    lines = [f"{title:<{width}}  " + "  ".join(f"{c:>10}" for c in columns) + f"  {'total':>8}"]
    totals = Counter()
    for kind in sorted(rows):
        counts = rows[kind]
        totals.update(counts)
        lines.append(f"{kind:<{width}}  " + "  ".join(f"{counts.get(c, 0):>10}" for c in columns)
                     + f"  {sum(counts.values()):>8}")
    lines.append(f"{'all':<{width}}  " + "  ".join(f"{totals.get(c, 0):>10}" for c in columns)
                 + f"  {sum(totals.values()):>8}")
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", type=int, default=100_000)
    parser.add_argument("--logs", type=int, default=10_000)
    parser.add_argument("--archives", type=int, default=2_000)
    parser.add_argument("--checkpoints", type=int, default=5_000)
    parser.add_argument("--outputs", type=int, default=5_000)
    parser.add_argument("--full-disks", type=int, default=500)
    parser.add_argument("--seed", type=int, default=13)
    args = parser.parse_args()
    crashes: list[str] = []
    with tempfile.TemporaryDirectory(prefix="spacecosim-fuzz-") as folder:
        work = Path(folder)
        fmu = build_fmu(FmuSource("lin", HERE.parent / "fixtures" / "fmus" / "sc_test_linear.py", ()),
                        target=work / "lin.fmu").path
        resolver = BuildingResolver()

        by_kind: dict[str, Counter] = defaultdict(Counter)
        first_problems: Counter = Counter()
        started = time.perf_counter()

        @seed(args.seed)
        @_settings(max(args.scenarios, 1))  # hypothesis refuses 0; the case runs only when asked for
        @given(st.data())
        def scenario_case(data):
            case = draw_scenario(data.draw, fmu)
            outcome, detail = load_outcome(case, resolver)
            by_kind[case.kind if "+" not in case.kind else "several at once"][outcome] += 1
            if outcome == "problems":
                first_problems[detail] += 1
            if outcome == "crash":
                crashes.append(f"scenario {case.kind}: {detail}\n  overrides {case.overrides}\n  files {case.files}")

        if args.scenarios:
            scenario_case()
            print(f"scenarios: {sum(sum(c.values()) for c in by_kind.values())} cases in "
                  f"{time.perf_counter() - started:.0f} s")
            print(table("mutation", by_kind, ["valid", "problems", "crash"]))
            print("\nmost frequent first problems:")
            for text, count in first_problems.most_common(15):
                print(f"  {count:>7}  {text}")

        logs = make_logs(work, fmu)
        log_kinds: dict[str, Counter] = defaultdict(Counter)
        started = time.perf_counter()

        @seed(args.seed)
        @_settings(max(args.logs, 1))
        @given(st.data())
        def log_case(data):
            name, case = draw_damage(data.draw, logs)
            outcome, detail = read_outcome(case, logs[name][1])
            log_kinds[f"{name}: {case.kind}"][outcome] += 1
            if outcome == "crash":
                crashes.append(f"log {name} {case.kind}: {detail}")

        if args.logs:
            log_case()
            print(f"\ndamaged logs: {sum(sum(c.values()) for c in log_kinds.values())} cases in "
                  f"{time.perf_counter() - started:.0f} s")
            print(table("log: damage", log_kinds, ["finished", "cut short", "damaged", "refused", "crash"]))
        edges_of_issue_21(args, work, fmu, resolver, crashes)
    for text in crashes[:50]:
        print(f"\nCRASH {text}", file=sys.stderr)
    print(f"\n{len(crashes)} crash(es)")
    return 1 if crashes else 0


def edges_of_issue_21(args: argparse.Namespace, work: Path, fmu: Path, resolver, crashes: list[str]) -> None:
    """The classes of tests/fuzz/edges.py, each with its table."""
    def fuzz(title: str, count: int, draw_case, outcome_of, kind_of, columns: list[str]) -> None:
        if not count:
            return
        kinds: dict[str, Counter] = defaultdict(Counter)
        started = time.perf_counter()

        @seed(args.seed)
        @_settings(count)
        @given(st.data())
        def case(data):
            drawn = draw_case(data.draw)
            outcome, detail = outcome_of(drawn)
            kinds[kind_of(drawn)][outcome] += 1
            if outcome == "crash":
                crashes.append(f"{title} {kind_of(drawn)}: {detail}\n  input {drawn!r:.500}")

        case()
        print(f"\n{title}: {sum(sum(c.values()) for c in kinds.values())} cases in "
              f"{time.perf_counter() - started:.0f} s")
        print(table(title, kinds, columns))

    good_fmu, good_package = fmu.read_bytes(), edges.make_package(fmu)
    fuzz("FMU archive", args.archives, lambda draw: edges.draw_archive(draw, good_fmu),
         lambda c: edges.archive_outcome(c, resolver), lambda c: c.kind, ["intact", "refused", "crash"])
    fuzz("SSP package", args.archives, lambda draw: edges.draw_archive(draw, good_package), edges.package_outcome,
         lambda c: c.kind, ["imported", "refused", "crash"])
    data, written = edges.make_checkpoint_log(work)
    fuzz("checkpoint log", args.checkpoints, lambda draw: edges.draw_checkpoint_damage(draw, data),
         lambda c: edges.checkpoint_outcome(c[0], written), lambda c: c[1],
         ["last", "earlier", "earlier, no note", "refused", "crash"])
    with edges.small_file_system(64 * 1024) as read_only:
        if read_only is not None:
            subprocess.run(["mount", "-o", "remount,ro", str(read_only)], capture_output=True)
        fuzz("output paths", args.outputs, edges.draw_outputs, lambda c: edges.output_outcome(c, read_only),
             lambda c: c.kind if c.kind.count("+") < 2 else "three or four at once", ["writable", "problems", "crash"])
    size = 256 * 1024
    with edges.small_file_system(size) as mount:
        if mount is None:
            print("\nfull file system: skipped (this machine cannot mount a tmpfs: needs root)")
        else:
            fuzz("full file system", args.full_disks, lambda draw: edges.draw_full_disk(draw, size),
                 lambda c: edges.full_disk_outcome(c, mount), lambda c: c.kind, ["completed", "disk full", "crash"])


if __name__ == "__main__":
    sys.exit(main())
