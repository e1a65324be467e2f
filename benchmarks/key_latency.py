"""Key-to-wire latency of ``rollo teleop``, beside the original package's design.

rollo: measured. ``rollo teleop --robot 127.0.0.1:PORT`` runs on a pseudo-terminal; the benchmark
types N keys (w and s alternately, so every key changes the datagram) at random gaps and stamps
each key's datagram as it arrives at a loopback UDP receiver.

Original: computed from its timing model with the same key times. Its control node read one key
per 10 Hz tick and published the twist; its communication node sent the current datagram at its
own 10 Hz tick (independent phase). So a key waits for the next control tick, then for the next
communication tick. The two phases are unknown, so the model pools 1000 draws of them (uniform,
seeded) over the same key times; ROS transport time is taken as zero, which favours the original.

Run: ``python benchmarks/key_latency.py [--keys 200] [--seed 1]``. Loopback only; bounded.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.cli.test_teleop_pty import PtyTeleop  # noqa: E402
from tests.conftest import Receiver  # noqa: E402

ORIGINAL_RATE_HZ = 10.0


def next_tick(t: np.ndarray, phase: float, period: float) -> np.ndarray:
    """First tick at or after t of a clock ticking at phase + k·period."""
    ticks: np.ndarray = phase + np.ceil((t - phase) / period) * period
    return ticks


def original_latency_s(key_s: np.ndarray, rng: np.random.Generator, draws: int = 1000) -> np.ndarray:
    period = 1.0 / ORIGINAL_RATE_HZ
    out = []
    for _ in range(draws):
        control_phase, comm_phase = rng.uniform(0.0, period, 2)
        read = next_tick(key_s, control_phase, period)
        sent = next_tick(read, comm_phase, period)
        out.append(sent - key_s)
    return np.concatenate(out)


def measure_rollo(keys: int, rng: np.random.Generator, out: Path) -> tuple[np.ndarray, np.ndarray]:
    receiver = Receiver()
    teleop = PtyTeleop(["--robot", f"127.0.0.1:{receiver.port}", "-o", str(out), "--overwrite"])
    key_times: list[float] = []
    expected: list[bytes] = []
    try:
        receiver.collect(count=2, timeout_s=30.0)
        for i in range(keys):
            key = "w" if i % 2 == 0 else "s"
            key_times.append(teleop.type(key))
            expected.append(bytes.fromhex("7C 50 10") if key == "w" else bytes.fromhex("7B 50 10"))
            time.sleep(float(rng.uniform(0.03, 0.08)))
        teleop.type("\x03")
        teleop.process.wait(timeout=30)
        receiver.collect(count=10**6, timeout_s=0.3)
    finally:
        teleop.close()
        receiver.close()
    arrivals = receiver.arrivals
    latency = []
    for t_key, datagram, t_next in zip(key_times, expected, [*key_times[1:], math.inf], strict=True):
        hit = next((a.t_s for a in arrivals if t_key <= a.t_s < t_next and a.data == datagram), math.nan)
        latency.append(hit - t_key)
    return np.array(key_times), np.array(latency)


def row(name: str, values_s: np.ndarray) -> str:
    ms = values_s * 1e3
    return f"{name:<48} {np.nanpercentile(ms, 50):8.2f} {np.nanpercentile(ms, 99):8.2f} {np.nanmax(ms):8.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keys", type=int, default=200)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    out = Path("/tmp") / f"rollo-key-latency-{args.seed}.rrd"
    key_s, rollo = measure_rollo(args.keys, rng, out)
    original = original_latency_s(key_s, rng)
    missing = int(np.isnan(rollo).sum())
    print(f"key-to-wire latency over {args.keys} keys (ms){'':<9}     p50      p99      max")
    print(row("rollo teleop (measured: pty → loopback UDP)", rollo))
    print(row("original design (model: 10 Hz read, 10 Hz send)", original))
    ratio50 = np.nanpercentile(original, 50) / np.nanpercentile(rollo, 50)
    ratio99 = np.nanpercentile(original, 99) / np.nanpercentile(rollo, 99)
    print(f"{'ratio original / rollo':<48} {ratio50:8.1f}x {ratio99:7.1f}x")
    if missing:
        print(f"warning: {missing} keys had no datagram before the next key")


if __name__ == "__main__":
    main()
