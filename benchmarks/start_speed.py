"""What a command's process without pandas and scipy buys (:mod:`rollo.process.imports`), where
they are installed beside rollo (this project's test environment: evo and FilterPy need them; a
lab laptop with Jupyter).

Each command line runs ``--runs`` times as a fresh process, as it is (their imports fail) and with
the trick off (``UNUSED_PACKAGES`` emptied: pyarrow and numba import them as they would); the
median wall time and peak RSS of each are printed side by side with their ratio.
The trick stays only where it buys ≥ 1.3× on one of them (the brief's rule for low-level tricks).

Run: ``python benchmarks/start_speed.py [--runs 7]``. Everything runs on the built-in simulator on
loopback, in a temporary folder.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.peak import measured  # noqa: E402
from rollo.process.imports import UNUSED_PACKAGES  # noqa: E402

RULE_RATIO = 1.3
_MAIN = "import sys\n{first}from rollo.cli.main import main\nsys.argv = ['rollo', *sys.argv[1:]]\nmain()\n"
AS_IS = _MAIN.format(first="")
TRICK_OFF = _MAIN.format(first="import rollo.process.imports\nrollo.process.imports.UNUSED_PACKAGES = ()\n")


def cases(folder: Path) -> dict[str, list[str]]:
    run = str(folder / "run.rrd")
    return {
        "rollo check RUN": ["check", run],
        "rollo eval RUN": ["eval", run, "--series", str(folder / "eval.rrd"), "--overwrite"],
        "rollo replay RUN": ["replay", run, "-o", str(folder / "replay.rrd"), "--overwrite"],
        "rollo square (simulator)": ["square", "-o", str(folder / "square.rrd"), "--overwrite"],
    }


def once(code: str, args: list[str]) -> tuple[float, float]:
    """(wall s, peak RSS MB) of one fresh process."""
    seconds, peak_mb, exit_code, stderr = measured([sys.executable, "-c", code, *args])
    if exit_code != 0:
        raise SystemExit(f"{' '.join(args)} failed: {stderr.strip()}")
    return seconds, peak_mb


def medians(samples: list[tuple[float, float]]) -> tuple[float, float]:
    return statistics.median(s for s, _ in samples), statistics.median(mb for _, mb in samples)


def alternating(args: list[str], runs: int) -> tuple[tuple[float, float], tuple[float, float]]:
    """(median wall s, median peak RSS MB) as it is and with the trick off, ``runs`` processes of
    each, alternating, so both see the same load."""
    as_is, off = [], []
    for _ in range(runs):
        as_is.append(once(AS_IS, args))
        off.append(once(TRICK_OFF, args))
    return medians(as_is), medians(off)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=7, help="fresh processes per command line (median)")
    args = parser.parse_args()
    present = [name for name in UNUSED_PACKAGES if importlib.util.find_spec(name) is not None]
    if not present:
        print(f"none of {', '.join(UNUSED_PACKAGES)} is installed here: nothing to compare")
        return 0
    print(f"installed here: {', '.join(present)}")
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        subprocess.run(
            [sys.executable, "-m", "rollo", "square", "-o", str(folder / "run.rrd")], check=True, capture_output=True
        )
        print(f"{'command line':28s} {'as it is':>15s} {'trick off':>16s} {'ratio':>6s}   peak RSS (median)")
        best = 0.0
        for label, case in cases(folder).items():
            once(AS_IS, case)  # numba's cache and the page cache warm for both
            (as_is_s, as_is_mb), (peer_s, peer_mb) = alternating(case, args.runs)
            ratio = peer_s / as_is_s
            best = max(best, ratio)
            print(
                f"{label:28s} {as_is_s * 1e3:12.0f} ms {peer_s * 1e3:13.0f} ms {ratio:5.2f}×"
                f"   {as_is_mb:.0f} / {peer_mb:.0f} MB"
            )
    print(f"rule: ≥ {RULE_RATIO}× on a time a user waits: {'met' if best >= RULE_RATIO else 'NOT met'} ({best:.2f}×)")
    return 0 if best >= RULE_RATIO else 1


if __name__ == "__main__":
    sys.exit(main())
