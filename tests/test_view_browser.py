"""The replays in a real browser (headless Chromium): the crane is drawn and the animation moves.

Screenshots are kept in ``$CRANE_PIN_TEST_OUTPUT/view/`` (default: the temporary folder), not in
the repository.
"""

import os
import re
import shutil
import subprocess
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from crane_pin.model import load
from crane_pin.simulation import simulate
from crane_pin.view import CraneScene, MeshcatServer, set_animation, write_replay_html
from crane_pin.wind.constant import ConstantWind

CHROMIUM = shutil.which("chromium")
OUT = Path(os.environ.get("CRANE_PIN_TEST_OUTPUT")
           or Path(tempfile.gettempdir()) / "crane-pin-test-output") / "view"
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="Debian package 'chromium' is not "
                                "installed (apt-get install -y chromium)")


def screenshot(url: str, name: str, budget_ms: int) -> np.ndarray:
    """Load ``url`` headless, let ``budget_ms`` of virtual time pass, return the RGB pixels."""
    OUT.mkdir(parents=True, exist_ok=True)
    png = OUT / f"{name}.png"
    png.unlink(missing_ok=True)
    with tempfile.TemporaryDirectory() as profile:
        subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                        "--no-first-run", "--disable-background-networking",
                        "--disable-component-update", "--disable-sync",
                        f"--user-data-dir={profile}", f"--screenshot={png}",
                        "--window-size=800,600", f"--virtual-time-budget={budget_ms}", url],
                       check=True, capture_output=True, timeout=90)
    return np.asarray(Image.open(png).convert("RGB")).astype(int)


def screenshots(url: str, shots: dict[str, int]) -> list[np.ndarray]:
    """:func:`screenshot` of ``url`` for each ``name: budget_ms``, all at once: Chromium spends
    its time waiting on the virtual-time budget, not on a core (1.8 s CPU in 6.6 s and 10.8 s
    for 0.5 s and 2.5 s budgets, load ~3; both together 12.2 s)."""
    with ThreadPoolExecutor(len(shots)) as pool:
        return list(pool.map(lambda shot: screenshot(url, *shot), shots.items()))


def gantry_pixels(img: np.ndarray) -> int:
    """Pixels of the gantry's orange (URDF rgba 0.85 0.55 0.1, shaded): red ≫ blue, r > g > b.
    meshcat's background is a blue-grey gradient, so a blank or error page has none."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(np.sum((r - b > 80) & (r > g) & (g > b)))


def changed_pixels(a: np.ndarray, b: np.ndarray) -> int:
    return int(np.sum(np.abs(a - b).sum(axis=-1) > 30))


@pytest.fixture(scope="module")
def runs():
    crane = load("shipyard_gantry")
    swinging = simulate(crane, duration=5, q0={"rope_1_sway_x": 0.3},
                        wind=ConstantWind(8.0, 30.0))
    ghost = simulate(crane, duration=5, q0={"rope_1_sway_y": 0.3})
    return crane, swinging, ghost


def test_static_replay_plays_offline(runs, tmp_path):
    crane, traj, ghost = runs
    page = write_replay_html(tmp_path / "replay.html", traj, ghost=ghost, target=(5.0, 5.0))
    text = page.read_text()
    # self-contained: the only URL in the page is the XHTML namespace string inside three.js
    assert set(re.findall(r"https?://[^\s\"'<>)]+", text)) <= {"http://www.w3.org/1999/xhtml"}
    assert not re.search(r"<(script|link|img)[^>]+(src|href)=", text)
    first, later = screenshots(page.as_uri(), {"static_t0.5": 500, "static_t2.5": 2500})
    assert gantry_pixels(first) > 500 and gantry_pixels(later) > 500
    assert changed_pixels(first, later) > 200  # the rope and hook moved


def test_live_viewer_draws_and_animates(runs):
    crane, traj, _ = runs
    with MeshcatServer() as server:
        scene = CraneScene(server.visualizer(), crane, traj).load()
        set_animation(scene)
        first, later = screenshots(server.web_url, {"live_t1": 1000, "live_t3": 3000})
    assert gantry_pixels(first) > 500 and gantry_pixels(later) > 500
    assert changed_pixels(first, later) > 200
