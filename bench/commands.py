"""Wall time of the main commands on the bundled example metro, as a user runs them.

    python bench/commands.py                 # essize profile, size and run, best of 3
    python bench/commands.py --against REV   # ... and the same commands of an earlier
                                             # commit (a git worktree), alternated

Each command runs in a fresh process (``essize ... --json``, the on-disk timetable cache
off, ``ESSIZE_CACHE=0``), so the figure includes the imports and the compiled network
kernel's load, as a user waits for them. With ``--against``, the earlier commit's code
runs from a temporary worktree (``python -c "from essize.cli import app; app()"`` with
that worktree first on ``PYTHONPATH``), the two alternated run by run so that the
machine's load falls on both; its best time is the peer, and the ratio is this code's
over it. The rows go to docs/benchmarks.md (:func:`common.record`).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, machine, record

STUDY = "configs/example-metro.yaml"
COMMANDS = {"profile": ["profile", STUDY], "size": ["size", STUDY], "run": ["run", STUDY]}


def timed(argv: list[str], code: Path, out: Path) -> float:
    """Wall time of one ``essize`` command [s], run with the code of ``code``."""
    env = dict(os.environ, ESSIZE_CACHE="0", PYTHONPATH=str(code))
    extra = ["--out", str(out)] if argv[0] == "run" else []
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "from essize.cli import app; app()", *argv,
                    *extra, "--json"], cwd=code, env=env, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="runs of each command (best kept)")
    ap.add_argument("--against", default=None, help="an earlier commit to time beside")
    args = ap.parse_args()
    print(f"essize bench/commands.py on {machine()}")
    with tempfile.TemporaryDirectory() as tmp:
        peer_code = None
        if args.against:
            peer_code = Path(tmp) / "peer"
            subprocess.run(["git", "worktree", "add", "--detach", "-f", str(peer_code),
                            args.against], cwd=ROOT, check=True, capture_output=True)
        try:
            for name, argv in COMMANDS.items():
                mine, theirs = [], []
                for k in range(args.repeat):
                    mine.append(timed(argv, ROOT, Path(tmp) / f"rep-{k}"))
                    if peer_code is not None:
                        theirs.append(timed(argv, peer_code, Path(tmp) / f"peer-rep-{k}"))
                best = min(mine)
                peer = None
                line = f"essize {name}: {best:.2f} s (runs {', '.join(f'{t:.2f}' for t in mine)})"
                if theirs:
                    ratio = best / min(theirs)
                    peer = f"{args.against[:10]}: {min(theirs):.2f} s, ratio {ratio:.2f}"
                    line += f"; {peer}"
                print(line)
                record("commands", f"essize {name} {STUDY}, a fresh process, best of "
                       f"{args.repeat}", best, "s", peer)
        finally:
            if peer_code is not None:
                subprocess.run(["git", "worktree", "remove", "--force", str(peer_code)],
                               cwd=ROOT, check=False, capture_output=True)


if __name__ == "__main__":
    main()
