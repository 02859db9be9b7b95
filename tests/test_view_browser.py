"""The 3-D replay's page in headless Chromium, driven over the DevTools protocol
(``--remote-debugging-pipe``): it draws the collision model's shapes where the robot is, moves them
with the time, asks for nothing over the network, stays small and opens quickly.

The tests skip, saying why, where no Chromium is installed (Debian: ``apt-get install chromium``).
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from view_browser import DevTools, Page
from view_pages import orange_pixels, page_data

from studies.view import write_view

SIZE_LIMIT_BYTES = 5_000_000
OPEN_LIMIT_S = 2.0
ROBOT_PIXELS_MIN = 400
"""Orange (link) pixels the robot must cover in a 1200 x 800 view."""


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator[DevTools]:
    executable = shutil.which("chromium") or shutil.which("chromium-browser")
    if executable is None:
        pytest.skip("no Chromium on PATH: the browser checks need Debian's 'chromium' (apt-get install chromium)")
    devtools = DevTools(executable, tmp_path_factory.mktemp("chromium-profile"))
    try:
        devtools.send("Browser.getVersion")
    except (OSError, RuntimeError, TimeoutError) as error:
        devtools.close()
        pytest.skip(f"Chromium ({executable}) does not answer on the DevTools pipe: {error}")
    yield devtools
    devtools.close()


def _robot_pixels(page: Page, image: np.ndarray) -> tuple[int, int]:
    """Orange pixels inside the robot's box on the page, and in the whole 3-D view (the text panel, whose
    tension legend runs through orange, left out)."""
    left, top, right, bottom = (max(int(round(v)), 0) for v in page.evaluate("spacebedView.screenBox('robot')"))
    panel = page.evaluate("(r => [r.left, r.top, r.right, r.bottom])"
                          "(document.getElementById('panel').getBoundingClientRect())")
    orange = orange_pixels(image)
    p_left, p_top, p_right, p_bottom = (int(round(v)) for v in panel)
    orange[p_top:p_bottom + 1, p_left:p_right + 1] = False
    return int(orange[top:bottom, left:right].sum()), int(orange.sum())


def test_the_page_draws_the_robot_and_moves_it_with_the_time(browser: DevTools, dual_arm_page: Path) -> None:
    with Page(browser, dual_arm_page.as_uri() + "#t=0.0") as page:
        assert page.evaluate("spacebedView.error") is None
        assert page.evaluate("spacebedView.time()") == 0.0
        start = page.screenshot()
        inside, everywhere = _robot_pixels(page, start)
        assert inside >= ROBOT_PIXELS_MIN and inside >= 0.95 * everywhere, (inside, everywhere)
        left, top, right, bottom = (max(int(round(v)), 0) for v in page.evaluate("spacebedView.screenBox('ghost')"))
        twin = start[top:bottom, left:right]
        assert right < page.evaluate("spacebedView.screenBox('robot')")[0], "the space twin stands beside the robot"
        assert np.sum(twin[..., 2] - twin[..., 0] > 0.15) >= 300, "the translucent blue space twin is drawn"
        end_s = float(page.evaluate("spacebedView.duration"))
        page.evaluate(f"location.hash = 't={end_s}'")
        page.evaluate("new Promise(done => setTimeout(done, 50))")
        assert page.evaluate("spacebedView.time()") == pytest.approx(end_s)
        end = page.screenshot()
        assert _robot_pixels(page, end)[0] >= ROBOT_PIXELS_MIN
        changed = np.abs(end[..., :3] - start[..., :3]).max(axis=2) > 0.15
        assert changed.sum() > 500, "the robot moved between the first and the last sample"
        worst = [family["worst"]["t"] for family in page_data(dual_arm_page)["collisions"]]
        jumps = page.evaluate("[...document.querySelectorAll('#clearance button')].map(b => (b.click(), "
                              "spacebedView.time()))")
        assert jumps == pytest.approx(worst), "each collision family's go button jumps to its worst time"
        assert page.requests() == [] and page.problems() == []


def test_play_advances_the_clock_and_pause_holds_it(browser: DevTools, two_link_page: Path) -> None:
    with Page(browser, two_link_page.as_uri() + "#t=0.5&speed=0.5&play") as page:
        before = page.evaluate("spacebedView.time()")
        page.evaluate("new Promise(done => setTimeout(done, 300))")
        assert page.evaluate("spacebedView.time()") > before + 0.05 and page.evaluate("spacebedView.playing()")
        page.evaluate("spacebedView.pause()")
        held = page.evaluate("spacebedView.time()")
        page.evaluate("new Promise(done => setTimeout(done, 100))")
        assert page.evaluate("spacebedView.time()") == held


def test_the_network_check_sees_a_request(browser: DevTools, two_link_page: Path, tmp_path: Path) -> None:
    """The checks above can fail: a page that loads an image from the network is caught (and blocked)."""
    canary = tmp_path / "canary.html"
    canary.write_text(two_link_page.read_text().replace(
        '<div id="view-pane"></div>', '<div id="view-pane"></div><img src="http://127.0.0.1:9/canary.png">', 1))
    with Page(browser, canary.as_uri()) as page:
        assert page.requests() == ["http://127.0.0.1:9/canary.png"]
        assert any("Content Security Policy" in problem for problem in page.problems())


def test_the_dual_arm_view_is_small_and_opens_quickly(browser: DevTools, dual_arm_run: Path) -> None:
    started = time.perf_counter()
    path = write_view(dual_arm_run)
    written_s = time.perf_counter() - started
    size = path.stat().st_size
    with Page(browser, path.as_uri() + "#t=2.0") as first:
        first_s, first_ms = first.open_s, first.page_open_ms
    with Page(browser, path.as_uri() + "#t=2.0") as page:
        print(f"dual-arm-reach view: {size / 1e6:.2f} MB, written in {written_s:.2f} s; ready {first_s:.2f}, "
              f"{page.open_s:.2f} s after navigation (page clock {first_ms:.0f}, {page.page_open_ms:.0f} ms)")
        assert size < SIZE_LIMIT_BYTES
        quicker_s = min(first_ms, page.page_open_ms) / 1000.0
        assert 0.0 < quicker_s < OPEN_LIMIT_S, "navigation to first frame, the quicker of two (one may meet a busy CPU)"
        inside, everywhere = _robot_pixels(page, page.screenshot())
        assert inside >= ROBOT_PIXELS_MIN and inside >= 0.95 * everywhere, (inside, everywhere)
        assert page.requests() == [] and page.problems() == []
