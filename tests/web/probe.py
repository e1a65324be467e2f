"""Run inside a private network namespace (see test_browser.py): a rollo command serving its run
to Rerun's web viewer (``--serve-web 0``), and a real headless browser (Debian's chromium, driven
by Playwright) opening the URL it printed. Prints one JSON line: how long until the map showed
the run's plan and estimate, the screenshot, and the same page with the stream cut (its URL
pointing at a port nothing serves) judged by the same check.

``python -m tests.web.probe OUT_DIR [live] [file]`` (both by default)."""

from __future__ import annotations

import io
import json
import re
import signal
import subprocess
import sys
import time
import urllib.parse
from pathlib import Path

import numpy as np
from PIL import Image

from rollo.record.style import PLAN, RIGHT

CHROMIUM = "/usr/bin/chromium"
#: Bounds, not timings: the wasm viewer compiles for seconds under the software renderer.
READY_TIMEOUT_S = 60.0
SHOWN_TIMEOUT_S = 120.0
#: A page with its stream cut is judged this long after its interface came up: at least this,
#: and half again what the served page took from its interface to the run (s).
SETTLED_AT_LEAST_S = 10.0
SETTLED_FACTOR = 1.5
#: The interface's mean grey level (0–255): light, where the loading screen is dark.
UI_UP_BRIGHTNESS = 150.0
#: A pixel is a colour's within this of its hue (of 256 for the circle: 7°), this saturated and
#: this bright (of 255): every other meaning's hue is 15° or more away (rollo.record.style).
HUE_TOLERANCE = 5.0
MIN_SATURATION = 60.0
MIN_VALUE = 120.0
VIEWPORT_PX = (1200, 750)


#: The run's blueprint on the page: the map in the left three sevenths, the series in the middle
#: two; both clear of the viewer's own top bar and side panel (fractions of the page).
MAP_REGION = ((0.08, 0.95), (0.01, 0.42))
SERIES_REGION = ((0.08, 0.95), (0.44, 0.71))
#: What must be drawn there: the plan (static, at any time cursor) on the map, and the right
#: wheel's command and speed (rows of the stream) in the series.
DRAWN = {"plan": (MAP_REGION, PLAN.color, 25), "right wheel": (SERIES_REGION, RIGHT.color, 100)}


def _hue(colour: tuple[int, int, int]) -> float:
    """A colour's hue on PIL's scale (0–255 for the full circle)."""
    hsv = Image.new("RGB", (1, 1), colour).convert("HSV").getpixel((0, 0))
    assert isinstance(hsv, tuple)
    return float(hsv[0])


def shown(png: bytes) -> dict[str, int]:
    """Pixels of each :data:`DRAWN` colour's hue in its region: a thin line is blended with the
    background by antialiasing (lighter, less saturated), its hue stays."""
    rgb = Image.open(io.BytesIO(png)).convert("RGB")
    hsv = np.asarray(rgb.convert("HSV"), dtype=np.float64)
    counts = {}
    height, width = hsv.shape[:2]
    for name, (((top, bottom), (left, right)), colour, _) in DRAWN.items():
        part = hsv[int(top * height) : int(bottom * height), int(left * width) : int(right * width)]
        h, sat, value = (part[..., k] for k in range(3))
        off = np.abs((h - _hue(colour) + 128.0) % 256.0 - 128.0)
        counts[name] = int(np.sum((off <= HUE_TOLERANCE) & (sat >= MIN_SATURATION) & (value >= MIN_VALUE)))
    return counts


def drawn(counts: dict[str, int]) -> bool:
    return all(counts[name] >= least for name, (_, _, least) in DRAWN.items())


def start(command: list[str], out: Path) -> tuple[subprocess.Popen[bytes], str]:
    """The command, its output in ``out/rollo.log``; the URL it prints (bounded)."""
    log = out / f"rollo-{command[0]}.log"
    with log.open("wb") as sink:
        process = subprocess.Popen([sys.executable, "-m", "rollo", *command], cwd=out, stdout=sink, stderr=sink)
    deadline = time.monotonic() + READY_TIMEOUT_S
    while time.monotonic() < deadline:
        found = re.search(r"web viewer at (http://\S+)", log.read_text())
        if found:
            return process, found.group(1)
        if process.poll() is not None:
            break
        time.sleep(0.1)
    process.kill()
    raise SystemExit(f"{command[0]} printed no URL: {log.read_text()[-2000:]}")


def ui_up(png: bytes) -> bool:
    """The viewer's interface is drawn (light), not its loading screen (dark)."""
    image = np.asarray(Image.open(io.BytesIO(png)).convert("L"), dtype=np.float64)
    return float(image.mean()) > UI_UP_BRIGHTNESS


def watch(page: object, url: str, out: Path, name: str, settle_s: float = SHOWN_TIMEOUT_S) -> dict[str, object]:
    """Open ``url``; screenshot every second until the run is drawn, or :data:`SHOWN_TIMEOUT_S`,
    or ``settle_s`` after the viewer's interface came up without it (a stream that is not there).
    How long each took."""
    started = time.monotonic()
    page.goto(url)  # type: ignore[attr-defined]
    up_s: float | None = None
    counts: dict[str, int] = {}
    png = b""
    while (now := time.monotonic() - started) < SHOWN_TIMEOUT_S:
        png = page.screenshot()  # type: ignore[attr-defined]
        counts = shown(png)
        if drawn(counts):
            (out / f"{name}.png").write_bytes(png)
            return {"drawn_s": round(now, 1), "ui_s": up_s, "counts": counts}
        if up_s is None and ui_up(png):
            up_s = round(now, 1)
        if up_s is not None and now - up_s > settle_s:
            break
        time.sleep(1.0)
    (out / f"{name}.png").write_bytes(png)
    return {"drawn_s": None, "ui_s": up_s, "counts": counts}


def listening() -> list[str]:
    """The namespace's listening TCP sockets (``ss -ltn``'s local addresses)."""
    done = subprocess.run(["ss", "-ltnH"], capture_output=True, text=True, check=True)
    return sorted(line.split()[3] for line in done.stdout.splitlines() if line.strip())


def main() -> None:
    from playwright.sync_api import sync_playwright

    out, kinds = Path(sys.argv[1]), sys.argv[2:] or ["live", "file"]
    made = [sys.executable, "-m", "rollo", "follow", "--square", "0.3", "-o", "file.rrd"]
    subprocess.run(made, cwd=out, check=True, capture_output=True)
    every = {
        # a run streamed live (on the virtual clock it is over at once: then it goes on serving)
        "live": ["square", "--forward-time", "2", "--turn-time", "2", "--serve-web", "0", "-o", "live.rrd"],
        "file": ["view", "--serve-web", "0", "file.rrd"],
    }
    commands = {kind: every[kind] for kind in kinds}
    result: dict[str, object] = {}
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(
            executable_path=CHROMIUM,
            args=["--no-sandbox", "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"],
        )
        page = browser.new_page(viewport={"width": VIEWPORT_PX[0], "height": VIEWPORT_PX[1]})
        for kind, command in commands.items():
            process, url = start(command, out)
            try:
                seen = watch(page, url, out, kind)
                seen.update(url=url, listening=listening())
                if kind == "live" and seen["drawn_s"] is not None:  # the same page, its stream cut
                    parsed = urllib.parse.urlsplit(url)
                    nothing = urllib.parse.quote("rerun+http://127.0.0.1:9/proxy", safe="")  # nothing serves
                    took = float(seen["drawn_s"]) - float(seen["ui_s"] or 0.0)  # type: ignore[arg-type]
                    settle_s = max(SETTLED_AT_LEAST_S, SETTLED_FACTOR * took)
                    seen["cut"] = watch(page, f"{parsed.scheme}://{parsed.netloc}/?url={nothing}", out, "cut", settle_s)
                    seen["cut_settle_s"] = settle_s
            finally:
                process.send_signal(signal.SIGINT)
                try:
                    process.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    process.kill()
            seen["exit"] = process.returncode
            result[kind] = seen
        browser.close()
    # an address others reach (here, in a namespace of loopback only, nobody): said so, and served there
    process, url = start(["view", "--serve-web", "0.0.0.0:0", "file.rrd"], out)
    try:
        result["exposed"] = {"url": url, "listening": listening()}
    finally:
        process.send_signal(signal.SIGINT)
        process.wait(timeout=30)
    result["exposed"]["log"] = (out / "rollo-view.log").read_text()  # type: ignore[index]
    result["exposed"]["exit"] = process.returncode  # type: ignore[index]
    print(json.dumps(result))


if __name__ == "__main__":
    main()
