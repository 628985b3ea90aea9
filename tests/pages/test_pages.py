"""The HTML pages in a real headless Chromium: every picture loads, nothing overflows.

The pages are those of a small real run in a temporary folder: ``ttm-pipe report`` of
planner demonstrations of pouring (extract, fit, infer, report against the bundled
truth) and the evaluation report of a tiny evaluation. One browser serves the module.
Without Chromium the module is skipped, except in CI (``CI`` set), where ``.ci/run``
installs it and its absence is an error.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from pathlib import Path

import pytest
from browser import WIDTH, available, browser, check_page
from selenium.webdriver.chrome.webdriver import WebDriver

from pipeline.io.taskspec import read_task_spec
from pipeline.io.writers import write_csv
from pipeline.model.synthesis.executions import sample_demonstrations
from pipeline.stages.evaluate import EvaluateOptions, evaluate
from pipeline.stages.extract import extract
from pipeline.stages.fit import fit
from pipeline.stages.infer import infer
from pipeline.stages.report import report

ROOT = Path(__file__).resolve().parents[2]
TRUTH = ROOT / "sample_logs" / "pouring" / "truth.json"

if not available():
    if os.environ.get("CI"):
        pytest.fail("CI needs /usr/bin/chromium and chromedriver: .ci/run installs them")
    pytest.skip("needs /usr/bin/chromium and /usr/bin/chromedriver", allow_module_level=True)


@pytest.fixture(scope="module")
def driver() -> Iterator[WebDriver]:
    with browser() as opened:
        yield opened


@pytest.fixture(scope="module")
def keypoints(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("pouring")
    spec = read_task_spec(ROOT / "sample_logs" / "specs" / "pouring.toml")
    (root / "labels").mkdir()
    demos = sample_demonstrations(spec, 6, seed=3)
    write_csv(root / "labels" / "labels.csv", [o for d in demos for o in d.observations])
    return extract([root / "labels"], root / "keypoints.parquet", show_progress=False).output


@pytest.fixture(scope="module")
def report_page(keypoints: Path) -> Path:
    root = keypoints.parent
    fit(keypoints, root / "apkm.json", show_progress=False, jobs=1)
    infer(root / "apkm.json", root / "constraints.json")
    # One pair's GMMs and one demonstration: every kind of picture, drawn in seconds.
    pairs = [("hold cup", "pour milk")]
    return report(root / "constraints.json", root / "report", TRUTH, pairs, demos=1).html


@pytest.fixture(scope="module")
def evaluation_page(keypoints: Path) -> Path:
    out = keypoints.parent / "evaluation"
    options = EvaluateOptions(scenarios=2, demos=3)
    result = evaluate(keypoints, TRUTH, out, options, jobs=1, show_progress=False)
    assert result.report is not None
    return result.report


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data.startswith(b"\x89PNG\r\n\x1a\n")
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


@pytest.mark.parametrize("name", ["report_page", "evaluation_page"])
def test_every_picture_loads_and_nothing_is_wider_than_the_window(
    name: str, driver: WebDriver, request: pytest.FixtureRequest, tmp_path: Path
) -> None:
    page: Path = request.getfixturevalue(name)
    shot = tmp_path / "screenshot.png"
    check = check_page(driver, page, shot)
    assert check.problems == []
    assert check.images == len(re.findall(r"<img ", page.read_text(encoding="utf-8")))
    assert check.images >= 2
    assert check.broken == ()
    assert check.inner_width == WIDTH
    assert check.scroll_width <= WIDTH
    # the screenshot is of the whole page, far longer than the window
    assert png_size(shot) == (WIDTH, check.height)
    assert check.height > 900  # the window's height


def test_a_broken_picture_and_a_page_too_wide_are_found(driver: WebDriver, tmp_path: Path) -> None:
    page = tmp_path / "bad.html"
    page.write_text(
        '<!DOCTYPE html><html><body><img alt="cut short" src="data:image/png;base64,iVBORw0K">'
        '<table><tr><td style="min-width: 2000px">wide</td></tr></table></body></html>',
        encoding="utf-8",
    )
    check = check_page(driver, page)
    assert check.broken == ("cut short",)
    assert check.scroll_width > WIDTH
    assert len(check.problems) == 2
