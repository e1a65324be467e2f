"""How fast ``rollo --help`` answers, beside ``python -c "import click"`` (issue 12, item 6).

Each command line runs ``--runs`` times as a fresh process; the median wall time is printed side
by side with the peer and their ratio (target: ``rollo --help`` within 2.5× the peer). Also shown:
a command's own help and a usage error, which must not import Rerun, numba or pyarrow either (the
benchmark says which of them each command line imported, from ``python -X importtime``).

Run: ``python benchmarks/help_speed.py [--runs 15]``. Nothing leaves the machine.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

TARGET_RATIO = 2.5
HEAVY = ("rerun", "numba", "pyarrow")
PEER = [sys.executable, "-c", "import click"]
CASES = {
    "rollo --help": ["--help"],
    "rollo square --help": ["square", "--help"],
    "rollo replay --help": ["replay", "--help"],
    "rollo square --order 0 (usage error)": ["square", "--order", "0"],
}


def rollo(args: list[str]) -> list[str]:
    return [sys.executable, "-m", "rollo", *args]


def median_s(command: list[str], runs: int) -> float:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        subprocess.run(command, capture_output=True, check=False, timeout=60)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def heavy_imports(command: list[str]) -> list[str]:
    """The heavy top-level packages the command line imported."""
    done = subprocess.run([command[0], "-X", "importtime", *command[1:]], capture_output=True, text=True, check=False)
    names = {line.rsplit("|", 1)[-1].strip() for line in done.stderr.splitlines() if line.startswith("import time")}
    return [name for name in HEAVY if name in names]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=15, help="runs per command line (median)")
    args = parser.parse_args()
    peer_s = median_s(PEER, args.runs)
    print(f"{'command line':40s} {'median':>9s} {'peer':>9s} {'ratio':>6s}  heavy imports")
    peer_label = 'python -c "import click" (peer)'
    print(f"{peer_label:40s} {peer_s * 1e3:7.1f} ms")
    ok = True
    for label, case in CASES.items():
        took_s = median_s(rollo(case), args.runs)
        heavy = heavy_imports(rollo(case))
        ratio = took_s / peer_s
        print(f"{label:40s} {took_s * 1e3:7.1f} ms {peer_s * 1e3:7.1f} ms {ratio:5.2f}×  {', '.join(heavy) or 'none'}")
        ok &= not heavy
        if case == ["--help"]:
            ok &= ratio <= TARGET_RATIO
    print(f"target: rollo --help within {TARGET_RATIO}× the peer, no heavy imports: {'met' if ok else 'NOT met'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
