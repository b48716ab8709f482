"""Render a recording in the real Rerun viewer, headless, and save a screenshot (for the README).

Needs Debian's mesa-vulkan-drivers (software Vulkan). Run:
``python tests/bench/screenshot.py recordings/demo.rrd docs/demo.png [--time 30]``.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import time
from pathlib import Path

import rerun_cli
from rerun.experimental import ViewerClient


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("rrd")
    ap.add_argument("png")
    ap.add_argument("--time", type=float, default=30.0, help="seconds into the run to show")
    ap.add_argument("--port", type=int, default=9877)
    args = ap.parse_args()
    exe = Path(rerun_cli.__file__).parent / "rerun"
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    viewer = subprocess.Popen([str(exe), "--headless", "--renderer", "vulkan", "--bind", "127.0.0.1",
                               "--port", str(args.port)], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        for _ in range(200):
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", args.port)) == 0:
                    break
            time.sleep(0.1)
        client = ViewerClient(f"rerun+http://127.0.0.1:{args.port}/proxy")
        client.open(str(Path(args.rrd).resolve()))
        time.sleep(3)
        client.set_time("time", duration=args.time, play_state="paused")
        time.sleep(3)
        Path(args.png).parent.mkdir(parents=True, exist_ok=True)
        client.save_screenshot(str(Path(args.png).resolve()))
        print(f"saved {args.png}")
    finally:
        os.killpg(viewer.pid, signal.SIGKILL)  # the binary, not a wrapper


if __name__ == "__main__":
    main()
