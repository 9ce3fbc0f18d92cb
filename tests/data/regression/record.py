"""Record, or compare against, every command's ``--json`` output on the bundled studies.

The guard rail of a refactor that must change no figure: record the outputs before the
change (``python tests/data/regression/record.py --record``), then compare the working tree
with them after it (``python tests/data/regression/record.py``; exit 1 on any difference).
Numbers are compared to ``rtol=1e-9`` (relative, with an absolute floor of 1e-9 for values
that are zero in the record); strings, keys and list lengths exactly. Keys that change from
run to run whatever the code (elapsed times, paths of temporary folders, versions) are
named in ``VOLATILE`` (and every key ending in ``time_s``) and skipped.

Each case runs the installed ``essize`` command from the repository root, as a user would.
tests/test_regression_record.py runs the quick cases on every suite; a change that moves a
figure on purpose records again and says so in its commit.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
HERE = Path(__file__).resolve().parent
METRO = "configs/example-metro.yaml"
PAPER = "configs/paper-case.yaml"

# keys whose values depend on the run, not on the code's figures
VOLATILE = {
    "elapsed_s", "run_time_s", "seconds", "wall_s", "cpu_s", "time_s", "duration_s",
    "created", "created_utc", "started", "finished", "timestamp", "date", "host",
    "essize_version", "versions", "python", "platform", "path", "out", "folder",
    "cache_dir", "study_path", "report", "files", "written",
    # the solver's summed interior-point iterations: which site programs are solved warm
    # (cached) and which in the worker pool depends on timing, not on the figures
    "iterations",
}


def cases(tmp: Path) -> list[tuple[str, list[str]]]:
    """The recorded commands: (name, argv after ``essize``)."""
    plans = tmp / "plans-size"
    out = [
        ("regen-metro", ["regen", METRO]),
        ("regen-paper", ["regen", PAPER]),
        ("timetable-metro", ["timetable", METRO]),
        ("timetable-paper", ["timetable", PAPER]),
        ("profile-metro", ["profile", METRO]),
        ("profile-paper", ["profile", PAPER]),
        ("validate-metro", ["validate", METRO]),
        ("validate-paper", ["validate", PAPER]),
        ("paper", ["paper"]),
        ("size-metro", ["size", METRO, "--out", str(plans)]),
        ("size-paper", ["size", PAPER]),
        ("run-metro", ["run", METRO, "--out", str(tmp / "run-a")]),
        ("run-paper", ["run", PAPER, "--out", str(tmp / "run-b")]),
        ("size-metro-supercaps", ["size", METRO, "--set",
                                  "sizing.technologies=[{preset: supercapacitor, "
                                  "energy_cost_eur_per_kwh: 1500}]",
                                  "--set", "sizing.energy_price_eur_per_kwh=0.15",
                                  "--set", "sizing.alternatives=[none, ess, both]"]),
        ("size-metro-demand", ["size", METRO, "--set",
                               "sizing.demand_charge_eur_per_kw_year=100"]),
        ("evaluate-metro-plan-ess", ["evaluate", METRO, str(HERE / "plan-ess.yaml")]),
        ("sweep-metro", ["sweep", METRO, "--set", "train.mass_t=190,210",
                         "--out", str(tmp / "sweep.csv")]),
        ("sensitivity-metro", ["sensitivity", METRO, "--vary", "train.mass_t=180:220",
                               "--out", str(tmp / "sens")]),
    ]
    return out


def evaluate_cases(tmp: Path) -> list[tuple[str, list[str]]]:
    """One ``evaluate`` case per plan that ``size --out`` wrote (found after it ran)."""
    found = sorted((tmp / "plans-size" / "plans").glob("*.yaml"))
    return [(f"evaluate-metro-{p.stem}", ["evaluate", METRO, str(p)]) for p in found]


def run_case(argv: list[str]) -> object:
    env = dict(os.environ, ESSIZE_CACHE="0", COLUMNS="200")
    proc = subprocess.run(
        ["essize", *argv, "--json"], cwd=ROOT, env=env, capture_output=True, text=True,
        check=False,
    )
    try:
        data = json.loads(proc.stdout)
    except json.JSONDecodeError:
        data = {"stdout": proc.stdout[-2000:]}
    out = {"exit_code": proc.returncode, "json": data}
    if proc.returncode:
        out["stderr"] = proc.stderr.strip().splitlines()[-3:]
    return out


def differences(a: object, b: object, where: str = "$") -> list[str]:
    """Where two JSON values differ beyond rtol=1e-9 (volatile keys skipped)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out: list[str] = []
        for k in sorted(set(a) | set(b)):
            if k in VOLATILE or k.endswith("time_s"):
                continue
            if k not in a or k not in b:
                out.append(f"{where}.{k}: present in only one")
                continue
            out += differences(a[k], b[k], f"{where}.{k}")
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{where}: length {len(a)} != {len(b)}"]
        out = []
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            out += differences(x, y, f"{where}[{i}]")
        return out
    num = (int, float)
    if isinstance(a, num) and isinstance(b, num) and not isinstance(a, bool):
        if math.isnan(a) and math.isnan(b):
            return []
        if math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-9):
            return []
        return [f"{where}: {a!r} != {b!r}"]
    if a != b:
        return [f"{where}: {str(a)[:80]!r} != {str(b)[:80]!r}"]
    return []


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--record", action="store_true", help="write the record (before a change)")
    ap.add_argument("--only", default="", help="run only the cases whose name contains this")
    args = ap.parse_args()
    failed = 0
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        todo = cases(tmp)
        done: set[str] = set()
        while todo:
            name, argv = todo.pop(0)
            done.add(name)
            needed = (name == "size-metro" and "evaluate" in args.only) or (
                name.startswith("run-") and "compare" in args.only)
            if args.only in name or needed:
                got = run_case(argv)
                path = HERE / f"{name}.json"
                if args.record:
                    path.write_text(json.dumps(got, indent=1, sort_keys=True) + "\n")
                    print(f"recorded {name} (exit {got['exit_code']})")
                else:
                    want = json.loads(path.read_text())
                    diff = differences(want, got)
                    failed += bool(diff)
                    print(f"{'DIFFERS' if diff else 'same   '} {name}")
                    for d in diff[:20]:
                        print(f"    {d}")
            if name == "size-metro":
                todo += [c for c in evaluate_cases(tmp) if c[0] not in done]
            if name == "run-metro":
                todo.append(("compare-runs", ["compare", str(tmp / "run-a"), str(tmp / "run-a")]))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
