"""Run inside a private network namespace (see test_natnet_clients.py): ``rollo sim`` as a Motive
stand-in on Motive's own ports, and independent NatNet clients reading it; prints what each
client received as one JSON line. ``python -m tests.mocap.natnet_probe unicast|multicast``."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import threading
import time

import numpy as np

from rollo.io.link import Endpoint
from rollo.mocap.client import NatNetClient, NatNetSettings

GROUP = "239.255.42.99"  # Motive's default
COMMAND_PORT = 1510  # Motive's default: the namespace has no other user of it
LISTEN_S = 1.5


def start_stand_in(multicast: bool, python: str = sys.executable) -> subprocess.Popen[str]:
    args = [python, "-m", "rollo", "sim", "--natnet", f"127.0.0.1:{COMMAND_PORT}", "--duration", "8"]
    args += ["--listen", "127.0.0.1:0"]
    args += ["--natnet-multicast", GROUP] if multicast else []
    args += ["-o", f"/tmp/rollo-natnet-probe-{'m' if multicast else 'u'}.rrd", "--overwrite"]
    sim = subprocess.Popen(args, stderr=subprocess.PIPE, text=True, cwd="/")  # the installed rollo, not a source tree
    assert sim.stderr is not None
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:
        line = sim.stderr.readline()
        if re.search(r"NatNet .* on udp 127\.0\.0\.1:\d+", line):
            return sim
        if not line and sim.poll() is not None:
            break
    sim.kill()
    raise SystemExit(f"the stand-in did not come up: {sim.stderr.read()}")


def rollo_client(multicast: bool) -> dict[str, object]:
    stamps: list[float] = []
    heights: list[float] = []
    lock = threading.Lock()

    def samples(t: np.ndarray, pose: np.ndarray, valid: np.ndarray) -> None:
        with lock:
            stamps.extend(t.tolist())
            heights.extend(pose[:, 0].tolist())

    settings = NatNetSettings(Endpoint("127.0.0.1", COMMAND_PORT), multicast_group=GROUP if multicast else None)
    client = NatNetClient(settings, time.time, samples, lambda _t, _text: None)
    try:
        client.connect()
        client.start()
        time.sleep(LISTEN_S)
    finally:
        client.close()
    t = np.array(stamps)
    return {
        "samples": len(t),
        "rate_hz": float((len(t) - 1) / (t[-1] - t[0])) if len(t) > 1 else 0.0,
        "increasing": bool(np.all(np.diff(t) > 0)),
        "duplicates": client.duplicates,
        "data_socket": client._data is not None,
    }


def libmotioncapture() -> dict[str, object]:
    code = f"""
import json, time, motioncapture
mc = motioncapture.connect("optitrack", {{"hostname": "127.0.0.1", "port_command": "{COMMAND_PORT}"}})
waits = 0
start = time.time()
while time.time() - start < {LISTEN_S}:
    mc.waitForNextFrame()
    waits += 1
body = mc.rigidBodies["Rollo"]
print(json.dumps({{"frames": waits, "seconds": time.time() - start, "height_m": float(body.position[1])}}))
"""
    done = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, timeout=30)
    if done.returncode:
        return {"error": done.stderr.strip().splitlines()[-1] if done.stderr.strip() else f"exit {done.returncode}"}
    result: dict[str, object] = json.loads(done.stdout)
    return result


def natnet_package() -> dict[str, object]:
    from natnet import NatNetClient as PackageClient

    frames: list[object] = []
    client = PackageClient(
        server_ip_address="127.0.0.1", local_ip_address="127.0.0.1", command_port=COMMAND_PORT, use_multicast=False
    )
    client.on_data_frame_received_event.handlers.append(frames.append)
    with client:
        start = time.monotonic()
        while time.monotonic() - start < LISTEN_S:
            client.update_sync()
            time.sleep(0.002)
    bodies = [body for frame in frames for body in frame.rigid_bodies if body.id_num == 1]  # type: ignore[attr-defined]
    return {"frames": len(frames), "height_m": float(bodies[-1].pos[1]) if bodies else None}


def main() -> None:
    mode = sys.argv[1]
    multicast = mode in ("multicast", "share")  # share: the benchmark's, libmotioncapture's share of the frames
    # the benchmark's before and after: another install's stand-in, read by this one's clients
    sim = start_stand_in(multicast, sys.argv[2] if len(sys.argv) > 2 else sys.executable)
    try:
        other = libmotioncapture() if multicast else natnet_package()
        ours = rollo_client(multicast)
    finally:
        sim.terminate()
        sim.wait(timeout=20)
    print(json.dumps({"mode": mode, "independent": other, "rollo": ours}))


if __name__ == "__main__":
    main()
