"""Exit codes as docs/commands.md promises them (issue 26, item 5): 2 for a usage error, found
while the options are parsed (before anything runs or is written), 1 for a run that failed, and
bare ``rollo`` is its help, not an error."""

from __future__ import annotations

from pathlib import Path

import pytest

from rollo.formats.inputs import BagTopics
from tests.conftest import invoke_rollo


def test_bare_rollo_prints_its_help_and_succeeds() -> None:
    done = invoke_rollo([])
    assert done.returncode == 0 and done.stderr == ""
    assert done.stdout.startswith("Usage: rollo [OPTIONS] COMMAND [ARGS]...")
    assert "square     Run the square test (UMBmark)" in done.stdout and "error" not in done.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["square", "--robot", "127.0.0.1:70000"],
            "Invalid value for '--robot': bad port '70000' in '127.0.0.1:70000'",
        ),
        (["square", "-o", "x.txt"], "Invalid value for '-o' / '--output': a recording ends in .rrd, not 'x.txt'"),
        (["teleop", "--driver", "127.0.0.1:x"], "Invalid value for '--driver': bad port 'x'"),
        (["drive", "--robot", "[::1"], "Invalid value for '--robot': bad address '[::1': missing ']'"),
        (["localize", "--listen", ":9"], "Invalid value for '--listen': bad address ':9': no host"),
        (["sim", "--natnet", "127.0.0.1:0"], "Invalid value for '--natnet': bad port '0'"),
        (["replay", "run.rrd", "-o", "x.csv"], "a recording ends in .rrd, not 'x.csv'"),
    ],
)
def test_a_usage_error_is_exit_2_in_one_line_and_writes_nothing(tmp_path: Path, args: list[str], message: str) -> None:
    done = invoke_rollo(args, cwd=tmp_path)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr
    assert (
        lines[0].startswith(f"rollo {args[0]}: error: ") and message in lines[0] and lines[0].endswith("(see --help)")
    )
    assert list(tmp_path.iterdir()) == []


def test_a_failed_run_is_exit_1(tmp_path: Path) -> None:
    (tmp_path / "notes.rrd").write_text("not a recording\n")
    done = invoke_rollo(["eval", str(tmp_path / "notes.rrd"), "--no-series"])
    assert done.returncode == 1 and done.stderr.startswith("rollo eval: error: ")


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"format": "rrd", "outage": (10.0, 20.0)}, "--vicon-outage needs 0 < LENGTH < EVERY, got 10,20"),
        ({"format": "mrclam", "outage": (10.0, 20.0)}, "--vicon-outage needs 0 < LENGTH < EVERY, got 10,20"),
        ({"format": "rrd", "robot_id": 3}, "--robot-id applies to --format mrclam, not to rrd"),
        # given at its default is given: the user asked for something this input does not have
        ({"format": "rrd", "robot_id": 1}, "--robot-id applies to --format mrclam, not to rrd"),
        ({"format": "mrclam", "meas_offset_s": 0.0}, "--meas-offset applies to --format rollo-ekf-run, rrd,"),
        ({"format": "mrclam", "robot_id": 6}, "--robot-id must be 1..5, got 6"),
        ({"format": "rosbag", "command": "forward:12"}, "--command applies to --format rollo-mocap-log, not to rosbag"),
        ({"format": "rollo-ekf-run", "mocap_rate_hz": 5.0}, "--mocap-rate applies to --format rollo-mocap-log, rrd,"),
        ({"format": "mrclam", "samplesize": 8}, "--samplesize applies to --format rrd, rollo-mocap-log, not to mrclam"),
        ({"format": "rrd", "loop_phase_s": 0.05}, "--loop-phase applies to --timing seed"),
        ({"format": "rrd", "timing": "seed", "smooth": True}, "--smooth needs --timing ordered"),
        ({"format": "mrclam", "mocap_noise": (-0.01, 0.0)}, "--vicon-noise must not be negative"),
        ({"format": "rrd", "bag": BagTopics(pose="/amcl_pose")}, "--pose applies to --format rosbag, not to rrd"),
    ],
)
def test_replay_settings_refuse_what_the_cli_refuses(settings: dict[str, object], message: str) -> None:
    """Issue 26, item 3: validation lives in the settings, so the Python API gives the CLI's
    errors (``ReplaySettings(outage=(10, 20))`` was accepted and failed later with "no
    measurements to filter")."""
    from rollo.run.replay import ReplayError, ReplaySettings

    with pytest.raises(ReplayError) as caught:
        ReplaySettings(Path("in"), **settings)  # type: ignore[arg-type]
    assert message in str(caught.value)


def test_replay_settings_default_as_the_cli_does() -> None:
    from rollo.filter.types import Init
    from rollo.formats.inputs import InputFormat
    from rollo.run.replay import ReplaySettings

    assert ReplaySettings(Path("run.csv")).init == Init.LOGGED  # a 2016 run: its logged estimate's pose
    assert ReplaySettings(Path("run.rrd"), format=InputFormat.RRD).init == Init.FIRST  # else the first measurement


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--format", "rrd", "--vicon-seed", "3"], "--vicon-seed applies to --format mrclam, not to rrd"),
        (["--format", "rrd", "--vicon-seed", "0"], "--vicon-seed applies to --format mrclam, not to rrd"),
        (["--format", "rrd", "--robot-id", "1"], "--robot-id applies to --format mrclam, not to rrd"),
        (["--format", "rrd", "--mocap-mode", "latest", "--timing", "seed"], None),
        (["--format", "rrd", "--vicon-outage", "10,20"], "--vicon-outage needs 0 < LENGTH < EVERY"),
        (["--format", "rrd", "--control", "/odom"], "--control applies to --format rosbag, not to rrd"),
        (["--format", "rrd", "--list"], "--list applies to --format rosbag"),
        (["--format", "rrd", "--mocap-mode", "mean", "--timing", "seed", "--loop-phase", "0.1"], None),
    ],
)
def test_replay_refuses_an_option_for_another_format_in_one_line(
    tmp_path: Path, args: list[str], message: str | None
) -> None:
    (tmp_path / "run.rrd").write_text("not read: the options are refused first\n")
    done = invoke_rollo(["replay", str(tmp_path / "run.rrd"), *args, "-o", str(tmp_path / "out.rrd")])
    if message is None:  # every option applies: the run starts (and fails on the input, exit 1)
        assert done.returncode == 1, done.stderr
        return
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1 and message in lines[0], done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.rrd"]


def test_replay_s_old_option_names_still_work_for_a_release_and_say_so(tmp_path: Path) -> None:
    """Issue 26, item 2: replay's MRCLAM options were ``--mocap-noise M,DEG``, ``--outage
    EVERY,LENGTH`` and ``--seed``, names the simulator's options use for other things; they are
    ``--vicon-noise``, ``--vicon-outage`` and ``--vicon-seed`` now. The old ones are taken, said."""
    (tmp_path / "run.rrd").write_text("not read\n")
    done = invoke_rollo(["replay", str(tmp_path / "run.rrd"), "--format", "rrd", "--outage", "10,20"])
    lines = done.stderr.strip().splitlines()
    assert lines[0] == "rollo replay: --outage is now --vicon-outage (the old name goes in the next release)"
    assert done.returncode == 2 and "--vicon-outage needs 0 < LENGTH < EVERY, got 10,20" in lines[1]
    both = invoke_rollo(["replay", str(tmp_path), "--format", "mrclam", "--vicon-seed", "1", "--seed", "2"])
    assert both.returncode == 2 and "give --vicon-seed or --seed, not both" in both.stderr
    assert "--outage" not in invoke_rollo(["replay", "--help"]).stdout.replace("--vicon-outage", "")


def test_the_simulator_s_seed_says_its_stream_and_its_old_name_still_works(tmp_path: Path) -> None:
    """Issue 26, item 2: ``--seed`` was the simulator's noise in the live commands and MRCLAM's in
    replay; it is ``--sim-seed`` now (and replay's ``--vicon-seed``), the old name taken, said."""
    done = invoke_rollo(["square", "--seed", "3", "--sim-seed", "3", "-o", str(tmp_path / "s.rrd")])
    assert done.returncode == 2
    assert done.stderr.splitlines() == [
        "rollo square: --seed is now --sim-seed (the old name goes in the next release)",
        "rollo square: error: give --sim-seed or --seed, not both (--seed is its old name) (see --help)",
    ]
    helped = invoke_rollo(["square", "--help"]).stdout
    assert "--sim-seed" in helped and "--seed " not in helped


def test_mocap_settings_refuse_what_the_cli_refuses() -> None:
    """Issue 26, item 3: the live commands' mocap rules live in ``mocap_settings``."""
    from rollo.errors import EndpointError
    from rollo.mocap.client import MocapError, UpAxis, mocap_settings

    assert mocap_settings("sim") is None
    with pytest.raises(MocapError, match=r"^--rigid-body needs --mocap natnet://HOST"):
        mocap_settings("sim", rigid_body="Rollo")
    with pytest.raises(MocapError, match=r"^--multicast, --up-axis need --mocap natnet://HOST"):
        mocap_settings("sim", multicast_group="239.255.42.99", up_axis=UpAxis.Y)
    with pytest.raises(MocapError, match=r"10\.0\.0\.1 is not a multicast group"):
        mocap_settings("natnet://127.0.0.1", multicast_group="10.0.0.1")
    with pytest.raises(EndpointError, match="expected sim or natnet://HOST"):
        mocap_settings("optitrack")
    settings = mocap_settings("natnet://127.0.0.1:1600", rigid_body="Rollo")
    assert settings is not None and str(settings) == "natnet://127.0.0.1:1600" and settings.up_axis == UpAxis.Y


def test_localize_refuses_a_robot_the_simulator_s_mocap_cannot_see(tmp_path: Path) -> None:
    """Issue 26, item 3: the Python API refuses what the CLI does, before anything opens."""
    from rollo.io.link import Endpoint
    from rollo.run.driving import ServiceSettings
    from rollo.run.localize import LocalizeError, run_localize

    settings = ServiceSettings(Endpoint("127.0.0.1", 0), robot="127.0.0.1:9", output=tmp_path / "l.rrd")
    with pytest.raises(LocalizeError, match="cannot localize a robot it does not simulate: give --mocap natnet://"):
        run_localize(settings, lambda _: None)
    assert list(tmp_path.iterdir()) == []


def test_calibration_rules_live_in_the_library() -> None:
    from rollo.run.calibrate import CalibrationError, check_calibration

    check_calibration(3, Path("p.toml"), None, False)
    for args, message in (
        ((1, Path("p.txt"), None, False), "-o p.txt: a parameter file ends in .toml"),
        ((2, Path("p.toml"), Path("t.tum"), False), "--truth is one run's"),
        ((2, Path("p.toml"), None, True), "--smooth tunes one run's smoother"),
    ):
        with pytest.raises(CalibrationError) as caught:
            check_calibration(*args)
        assert str(caught.value).startswith(message)
