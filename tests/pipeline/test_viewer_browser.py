"""The dataset viewer's page in a real headless browser (Debian's Chromium, driven by
Playwright): the page loads, a filter narrows the grid, an image and its overlay render, an
exclusion is written, and live mode picks up a dataset that grew.

Needs ``chromium`` (``apt-get install chromium``; ``make test`` installs it where it can). Where
it is missing the test is skipped, except with ``REQUIRE_TOOLS=1`` (CI), where it fails.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from pipeline.exclusions import read_exclusions
from pipeline.viewer.app import create_app
from pipeline.viewer.dataset import ViewerDataset
from pipeline.viewer.heatmaps import ModelHeatmaps
from pipeline.viewer.images import ACTION_RGB
from tests.models import write_model_folder
from tests.pipeline.viewer_data import ATTEMPTS, collect_logs, write_dataset
from tests.serving import Served

CHROMIUM = os.environ.get("VIEWER_CHROMIUM") or shutil.which("chromium")
TIMEOUT_MS = 20_000

if os.environ.get("REQUIRE_TOOLS") == "1":  # CI: a missing browser or driver fails
    if CHROMIUM is None:
        raise RuntimeError("REQUIRE_TOOLS=1 but no chromium: apt-get install chromium")
    from playwright import sync_api
else:
    if CHROMIUM is None:
        pytest.skip("no chromium to drive (apt-get install chromium)", allow_module_level=True)
    sync_api = pytest.importorskip("playwright.sync_api")


@pytest.fixture
def browser_page():
    with sync_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(
            executable_path=CHROMIUM, headless=True, args=["--no-sandbox"]
        )
        page = browser.new_page(viewport={"width": 1400, "height": 1000})
        page.set_default_timeout(TIMEOUT_MS)
        errors: list[str] = []
        page.on("pageerror", lambda error: errors.append(str(error)))
        yield page
        browser.close()
        assert not errors, f"the page raised: {errors}"


def _cards(page) -> int:
    return page.locator("#grid .card").count()


def _wait_cards(page, count: int) -> None:
    page.wait_for_function(f"document.querySelectorAll('#grid .card').length === {count}")


def test_the_page_filters_renders_excludes_and_goes_live(browser_page, tmp_path: Path) -> None:
    logs = collect_logs(tmp_path)
    tuples, labels = write_dataset(tmp_path, logs[:2])
    model = tmp_path / "model"
    write_model_folder(model)
    exclusions = tmp_path / "exclusions.json"
    dataset = ViewerDataset(tuples, [labels], exclusions)
    server = Served(create_app(dataset, ModelHeatmaps(model, backend="torch")))
    page = browser_page
    try:
        page.goto(server.url)
        _wait_cards(page, 2 * ATTEMPTS)
        assert "label:grasp" not in page.inner_text("#grid")  # labels shown by kind
        assert page.locator("#grid .card .labels").first.inner_text().startswith("grasp ")

        # A filter narrows the grid.
        page.select_option("#f-round", "1")
        _wait_cards(page, ATTEMPTS)
        assert all("round 1" in t for t in page.locator("#grid .card .meta").all_inner_texts())

        # An image, its overlay and the heatmap render.
        images = "[...document.querySelectorAll('#grid img')]"
        page.wait_for_function(f"{images}.every(i => i.complete && i.naturalWidth > 0)")
        first = page.locator("#grid .card").first
        shot = first.locator("img.before").screenshot()
        image = cv2.imdecode(np.frombuffer(shot, np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
        magenta = np.all(np.abs(image.astype(int) - ACTION_RGB) < 40, axis=-1)
        assert magenta.sum() > 20, "the executed action is not drawn on the image before"
        assert first.locator("img.heatmap").evaluate("i => i.naturalWidth") > 0
        assert page.locator("#grasp-rate").evaluate("i => i.naturalWidth") > 0

        # Excluding the episode writes the exclusion list and marks its cards.
        episode = int(first.get_attribute("data-episode"))
        first.locator("button.exclude").click()
        page.wait_for_selector("#grid .card.excluded")
        written = read_exclusions(exclusions).episodes
        assert [e.episode_index for e in written] == [episode]
        assert written[0].action_ids == tuple(range(ATTEMPTS))
        assert _cards(page) == page.locator("#grid .card.excluded").count() == ATTEMPTS

        # Live mode picks up the dataset converted again with the third log.
        page.select_option("#f-round", "")
        _wait_cards(page, 2 * ATTEMPTS)
        page.check("#live")
        write_dataset(tmp_path, logs)
        _wait_cards(page, 3 * ATTEMPTS)
        assert page.get_attribute("#total", "data-total") == str(3 * ATTEMPTS)
    finally:
        server.stop()
