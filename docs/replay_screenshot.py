"""Screenshot of the Rerun viewer on a replay at one instant (the README's picture).

    xvfb-run -a -s "-screen 0 3400x2000x24" python docs/replay_screenshot.py RUN_DIR/replay.rrd OUT.png T

Starts the native viewer (the rerun-sdk's own, on the virtual display; Mesa's llvmpipe renders
it), opens the replay, pauses the time cursor at T simulated seconds and saves the viewer's
window, then reduces the PNG to a 256-colour palette. The display is larger than the window so
that the pointer, at the display's centre, hovers over nothing.
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import rerun as rr
from PIL import Image

WINDOW = "1600x900"


def main(rrd: str, png: str, t: float) -> None:
    # The SDK finds its viewer on PATH: the one installed beside this interpreter.
    os.environ["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"
    viewer = rr.Viewer.spawn(port=9911, hide_welcome_screen=True, extra_args=["--window-size", WINDOW])
    try:
        time.sleep(3)  # the window and its renderer come up
        viewer.open(str(Path(rrd).resolve()))
        time.sleep(5)  # the recording loads
        viewer.set_time("sim_time", duration=t, play_state="paused")
        time.sleep(4)  # a few frames are painted at the new time
        raw = Path(png).with_suffix(".raw.png")
        viewer.save_screenshot(str(raw.resolve()))
    finally:
        viewer.quit()
    Image.open(raw).convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(png, optimize=True)
    raw.unlink()


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], float(sys.argv[3]))
