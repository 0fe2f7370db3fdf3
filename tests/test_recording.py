"""`recording.html` looked at in a real browser (headless Debian chromium).

The screenshot of a short run's recording is compared pixel by pixel with a
screenshot of an empty Meshcat page (the same background, nothing in it):
the pixels that differ are the scene. The framed view must put the robot,
the table and the object over a good part of the frame's centre; the
unframed default view (the whole workspace from far away) filled 10 % of
it.
"""

import os
import shutil
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from fusion_systems.cli.sim import main

CHROMIUM = shutil.which("chromium")
pytestmark = pytest.mark.skipif(
    CHROMIUM is None,
    reason="Debian's chromium is not installed (make system-packages as root)")

WIDTH, HEIGHT = 1024, 768
# Per-channel difference (of 255) from the empty page that counts as scene.
SCENE_THRESHOLD = 25


def screenshot(html: Path, png: Path) -> np.ndarray:
    """The page as (HEIGHT, WIDTH, 3) floats in [0, 1], rendered by headless
    chromium on the CPU (SwiftShader)."""
    # Headless chromium 156 with --virtual-time-budget hangs on the
    # recording (three 120 s attempts in one CI run; 150 s on an idle
    # machine), so the page gets a real-time load budget instead: chromium
    # takes the screenshot once the page has loaded (13 s here), or after
    # --timeout. A hung attempt is killed with its helper processes (left
    # running, they would starve the next attempt) and retried in a fresh
    # profile. The profile lives beside the screenshot, in pytest's
    # temporary directory: chromium's helpers can still be writing to it
    # after the browser exits.
    attempts = 3
    for attempt in range(attempts):
        profile = png.parent / f"{png.stem}_profile_{attempt}"
        browser = subprocess.Popen(
            [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu",
             "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
             "--disable-background-networking",
             "--disable-component-update", "--disable-sync",
             "--no-first-run", f"--user-data-dir={profile}",
             f"--window-size={WIDTH},{HEIGHT}", "--timeout=60000",
             f"--screenshot={png}", html.resolve().as_uri()],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True)
        try:
            assert browser.wait(timeout=120) == 0, "chromium failed"
            break
        except subprocess.TimeoutExpired:
            os.killpg(browser.pid, signal.SIGKILL)
            browser.wait()
            if attempt == attempts - 1:
                raise
    return imread(png)[:, :, :3]


def scene_share(image: np.ndarray, empty: np.ndarray) -> tuple[float, float]:
    """Shares of scene pixels in the whole frame and in its central half
    (the middle half of its width and of its height)."""
    scene = (np.abs(image - empty) * 255 > SCENE_THRESHOLD).any(axis=2)
    h, w = scene.shape
    return (float(scene.mean()),
            float(scene[h // 4:3 * h // 4, w // 4:3 * w // 4].mean()))


def _empty_page(tmp_path) -> Path:
    from pydrake.geometry import Meshcat, MeshcatParams

    meshcat = Meshcat(MeshcatParams(port=0))
    for path in ("/Grid", "/Axes"):
        meshcat.SetProperty(path, "visible", False)
    page = tmp_path / "empty.html"
    page.write_text(meshcat.StaticHtml())
    return page


def test_recording_opens_framed_on_the_hand_and_the_object(tmp_path):
    out = tmp_path / "run"
    # Ideal: the same scene, without the model acquisition before the run.
    assert main(["run", "--out", str(out), "--duration", "0.3",
                 "--scenario_name", "Ideal"]) == 0
    image = screenshot(out / "recording.html", tmp_path / "recording.png")
    empty = screenshot(_empty_page(tmp_path), tmp_path / "empty.png")
    assert image.shape == empty.shape == (HEIGHT, WIDTH, 3)
    whole, centre = scene_share(image, empty)
    print(f"scene pixels: {whole:.0%} of the frame, {centre:.0%} of its "
          "central half")
    # The unframed view measured 4 % and 10 %; the framed one 32 % and 46 %.
    assert centre > 0.3 and whole > 0.15
