"""A viewer in any browser (issue 29, item 3): ``--serve-web`` served to a real headless
browser (Debian's chromium, software rendering, driven by Playwright), in a private network
namespace (loopback only: neither the viewer nor the browser reaches anything else). The page
loads, connects and draws the run with its blueprint: the plan on the map and the wheel speeds
in the series; the same page with its stream cut draws neither."""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import ROOT

CHROMIUM = Path("/usr/bin/chromium")
#: The probe's whole run: two pages and a cut one, each bounded inside (s).
PROBE_TIMEOUT_S = 400.0

#: The browser takes 40 s of a 2-core machine, on its own: it runs as a step of its own (CI's,
#: after the suite), not inside the suite's 5 minutes.
ASKED = os.environ.get("ROLLO_BROWSER_TEST") == "1"
needs_browser = pytest.mark.skipif(
    not ASKED, reason="the browser test runs on its own: ROLLO_BROWSER_TEST=1 pytest -n 0 tests/web (CI does)"
)


def _missing() -> str | None:
    """What the asked-for browser test lacks (it fails then: CI asks, and has them)."""
    if not CHROMIUM.exists():
        return "Debian's chromium (apt-get install chromium)"
    if importlib.util.find_spec("playwright") is None:
        return "Playwright (pip install -e '.[test]')"
    if shutil.which("unshare") is None:
        return "unshare (util-linux), for a private network namespace"
    return None


@pytest.fixture(scope="module")
def probe(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, object]]:
    missing = _missing()
    if missing is not None:
        pytest.fail(f"ROLLO_BROWSER_TEST=1 asks for the browser test, which needs {missing}")
    out = tmp_path_factory.mktemp("web")
    done = subprocess.run(
        # the live stream in the suite (a served file draws the same way: the probe's default runs both)
        ["unshare", "-n", "sh", "-c", f"ip link set lo up && exec {sys.executable} -m tests.web.probe {out} live"],
        capture_output=True, text=True, timeout=PROBE_TIMEOUT_S, cwd=ROOT, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    result: dict[str, dict[str, object]] = json.loads(done.stdout.strip().splitlines()[-1])
    print(json.dumps(result, indent=1))
    return result


@needs_browser
@pytest.mark.wallclock
@pytest.mark.slow
def test_a_live_run_is_drawn_in_the_browser_and_not_when_its_stream_is_cut(probe: dict[str, dict[str, object]]) -> None:
    live = probe["live"]
    assert live["drawn_s"] is not None, live  # the plan on the map, the wheel speeds in the series
    cut = live["cut"]
    assert isinstance(cut, dict)
    assert cut["ui_s"] is not None and cut["drawn_s"] is None, cut  # the viewer up, the run not there
    assert cut["counts"] == {"plan": 0, "right wheel": 0}
    assert live["exit"] == 0  # after the run it served until Ctrl-C


@needs_browser
@pytest.mark.wallclock
@pytest.mark.slow
def test_the_default_binds_are_loopback_and_another_address_is_said_and_named(
    probe: dict[str, dict[str, object]],
) -> None:
    listening = probe["live"]["listening"]
    assert isinstance(listening, list) and len(listening) == 2  # the page and the stream, nothing else
    assert all(address.startswith("127.0.0.1:") for address in listening), listening
    exposed = probe["exposed"]
    log = str(exposed["log"])
    assert "rollo: warning: the web viewer listens on 0.0.0.0 (ports any and the next): anyone who can" in log
    exposed_at = exposed["listening"]
    assert isinstance(exposed_at, list) and {address.split(":")[0] for address in exposed_at} == {"0.0.0.0"}
    assert "127.0.0.1" not in str(exposed["url"]) and exposed["exit"] == 0
