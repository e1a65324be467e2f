"""Seeded, bounded fuzzing of every input rollo reads: truncations and bit flips of a real .rrd,
a 2016 csv, an MRCLAM table and NatNet packets. Each mutation either reads or is a named rollo
error: never another exception (a traceback), an abort or a hang."""

from __future__ import annotations

import random
import time
from pathlib import Path

import pytest

from rollo.errors import RolloError
from rollo.formats.mrclam import read_odometry
from rollo.formats.rollo2016 import read_ekf_run
from rollo.mocap.natnet import NatNetError, decode_packet
from rollo.run.check import check_recording
from tests.conftest import DATASETS, invoke_rollo, run_rollo

SEED = 11
#: A mutation that takes longer than this counts as a hang (s).
HANG_S = 30.0
EKF_RUN = DATASETS / "rollo_2016" / "ekf_runs_280216" / "05fL19R12-EKF-q-1-0-r10wrttime.csv"
MRCLAM_ODOMETRY = DATASETS / "MRCLAM" / "MRCLAM_Dataset6" / "Robot1_Odometry.dat"
NATNET = DATASETS / "NatNet_real_packets_python_natnet"


def mutations(data: bytes, count: int, rng: random.Random) -> list[bytes]:
    """``count`` copies of ``data``: half cut short at a random byte, half with one bit flipped."""
    out = []
    for k in range(count):
        if k % 2:
            out.append(data[: rng.randrange(len(data))])
        else:
            flipped = bytearray(data)
            position = rng.randrange(len(flipped))
            flipped[position] ^= 1 << rng.randrange(8)
            out.append(bytes(flipped))
    return out


def outcome(read: object, path: Path) -> str:
    started = time.monotonic()
    try:
        read(path)  # type: ignore[operator]
        result = "read"
    except RolloError:
        result = "error"
    assert time.monotonic() - started < HANG_S, f"{path}: a hang"
    return result


@pytest.fixture(scope="module")
def real_rrd(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    path = tmp_path_factory.mktemp("fuzz") / "square.rrd"
    assert invoke_rollo(["square", "--forward-time", "1", "--turn-time", "1", "-o", str(path)]).returncode == 0
    return path.read_bytes()


@pytest.mark.slow
def test_mutated_recordings_read_or_fail_in_one_line(real_rrd: bytes, tmp_path: Path) -> None:
    rng = random.Random(SEED)
    results = []
    for k, data in enumerate(mutations(real_rrd, 40, rng)):
        path = tmp_path / f"m{k}.rrd"
        path.write_bytes(data)
        results.append(outcome(check_recording, path))
        path.unlink()
    print(f"rrd: 40 mutations, {results.count('read')} read, {results.count('error')} errors")
    assert results.count("error") >= 10  # the reader does see most of them


@pytest.mark.slow
def test_mutated_recordings_through_the_cli(real_rrd: bytes, tmp_path: Path) -> None:
    """check and eval read all six in one process each (a row per recording: read, or its one-line
    error), replay one at a time (its error is the command's one line)."""
    rng = random.Random(SEED + 1)
    mutated = []
    for k, data in enumerate(mutations(real_rrd, 6, rng)):
        mutated.append(tmp_path / f"m{k}.rrd")
        mutated[-1].write_bytes(data)
    names = [str(path) for path in mutated]
    for command in (["check", *names], ["eval", *names, "--no-series"]):
        result = run_rollo(command, timeout_s=HANG_S)
        assert result.returncode in (0, 1), (command, result.returncode, result.stderr)
        assert "Traceback" not in result.stdout + result.stderr and "panicked" not in result.stderr, result.stderr
        rows = {line.split()[0]: line for line in result.stdout.splitlines()[1:-1]}
        assert all(name in rows for name in names), result.stdout  # every recording its row
        assert all("recordings |" in line for line in result.stderr.splitlines()), result.stderr  # progress only
    for path in mutated:
        result = run_rollo(["replay", str(path)], timeout_s=HANG_S)
        assert result.returncode in (0, 1), (path, result.returncode, result.stderr)
        assert "Traceback" not in result.stderr and "panicked" not in result.stderr, result.stderr
        assert len(result.stderr.strip().splitlines()) <= (1 if result.returncode else 8), result.stderr


@pytest.mark.skipif(not EKF_RUN.exists(), reason=f"{EKF_RUN} is not here (../shared/datasets)")
def test_mutated_2016_runs(tmp_path: Path) -> None:
    rng = random.Random(SEED)
    results = []
    for k, data in enumerate(mutations(EKF_RUN.read_bytes(), 60, rng)):
        path = tmp_path / f"m{k}.csv"
        path.write_bytes(data)
        results.append(outcome(read_ekf_run, path))
    print(f"2016 csv: 60 mutations, {results.count('read')} read, {results.count('error')} errors")
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"series,t_rel_s\n\xff\xfe\x00\x81")
    assert outcome(read_ekf_run, binary) == "error"


@pytest.mark.skipif(not MRCLAM_ODOMETRY.exists(), reason=f"{MRCLAM_ODOMETRY} is not here (../shared/datasets)")
def test_mutated_mrclam_tables(tmp_path: Path) -> None:
    rng = random.Random(SEED)
    head = MRCLAM_ODOMETRY.read_bytes()[:20_000]  # the first few hundred lines: fast, the same format
    results = []
    for k, data in enumerate(mutations(head, 30, rng)):
        path = tmp_path / f"m{k}.dat"
        path.write_bytes(data)
        results.append(outcome(read_odometry, path))
    print(f"MRCLAM: 30 mutations, {results.count('read')} read, {results.count('error')} errors")


@pytest.mark.skipif(not NATNET.exists(), reason=f"{NATNET} is not here (../shared/datasets)")
def test_mutated_natnet_packets() -> None:
    rng = random.Random(SEED)
    packets = sorted(NATNET.glob("*.bin"))
    assert packets
    counts = {"read": 0, "error": 0}
    for packet in packets:
        for data in mutations(packet.read_bytes(), 100, rng):
            try:
                decode_packet(data, (3, 0))
                counts["read"] += 1
            except NatNetError:
                counts["error"] += 1
    print(f"NatNet: {100 * len(packets)} mutations, {counts}")
