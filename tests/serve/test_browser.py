"""A real browser on the dashboard: Debian's Chromium driven by Playwright, headless.

It opens the console of a simulated run played on the wall clock, sees the robots move (their
positions in the page change between two reads), dispatches a task through the page's form,
and sees the team allocate and complete it. Skipped, saying why, only when no Chromium is
installed (`.ci/run` installs Debian's `chromium`).
"""

from __future__ import annotations

import shutil
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from bnmrta.io.mission_file import load_mission
from bnmrta.serve.app import create_app
from bnmrta.serve.server import ConsoleServer
from bnmrta.serve.simulated import SimulatedRun
from tests.conftest import MISSIONS, WALL_CLOCK

TOKEN = "browser-test-token-0123456789"
CHROMIUM_FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--no-first-run"]
pytestmark = [pytest.mark.timeout(180), WALL_CLOCK]


def chromium() -> str | None:
    for candidate in ("/usr/bin/chromium", shutil.which("chromium"),
                      shutil.which("chromium-browser")):
        if candidate and Path(candidate).exists():
            return candidate
    return None


@pytest.fixture
def browser() -> Iterator[Any]:
    exe = chromium()
    if exe is None:
        pytest.skip("no Chromium found (/usr/bin/chromium): apt-get install chromium")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, headless=True, args=CHROMIUM_FLAGS)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture
def console() -> Iterator[tuple[SimulatedRun, ConsoleServer]]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = load_mission(MISSIONS / "ch8_distributed.yaml")
    run = SimulatedRun(m, speed=2.0).start()
    server = ConsoleServer(create_app(run.source, TOKEN), port=0).start()
    try:
        yield run, server
    finally:
        server.stop()
        run.stop()


def positions(page: Any) -> dict[str, str]:
    rows = page.locator("#robots tbody tr")
    return {rows.nth(i).get_attribute("data-id"): rows.nth(i).locator(".pos").inner_text()
            for i in range(rows.count())}


def task_row(page: Any, tid: str) -> dict[str, str]:
    row = page.locator(f'#tasks tbody tr[data-id="{tid}"]')
    if row.count() == 0:
        return {}
    return {"status": row.locator(".status").inner_text(),
            "holders": row.locator(".holders").inner_text()}


def wait_for(what: Any, timeout: float) -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = what()
        if got:
            return got
        time.sleep(0.1)
    raise AssertionError(f"not within {timeout} s")


def test_dashboard_shows_robots_moving_and_a_task_sent_from_the_form_completed(
        browser: Any, console: tuple[SimulatedRun, ConsoleServer]) -> None:
    run, server = console
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(f"{server.url}/#token={TOKEN}")
    page.wait_for_selector("#robots tbody tr[data-id='R6']", timeout=20_000)
    assert page.locator("#conn").inner_text() == "live"
    assert page.locator("#title").inner_text() == "ch8-distributed"

    # the robots move: two reads of the page a second apart differ
    wait_for(lambda: page.locator("#tasks .status", has_text="in progress").count(), 20)
    before = positions(page)
    time.sleep(1.0)
    after = positions(page)
    assert set(before) == set(after) == {f"R{i}" for i in range(1, 7)}
    assert any(before[r] != after[r] for r in before), (before, after)

    # a task through the form: the arm robots' corner of the map
    form = page.locator("#add-task")
    form.locator("input[name=id]").fill("T9")
    form.locator("input[name=skills]").fill("driving, arm")
    form.locator("input[name=x]").fill("-20")
    form.locator("input[name=y]").fill("-20")
    form.locator("select[name=priority]").select_option("high")
    form.locator("button[type=submit]").click()
    wait_for(lambda: page.locator("#answer").inner_text().startswith("sent"), 10)
    allocated = wait_for(lambda: (row := task_row(page, "T9")) and row["holders"] and row, 30)
    assert allocated["holders"] in {"R4", "R5", "R6"}
    wait_for(lambda: task_row(page, "T9").get("status") == "completed", 60)

    # the harness: every update the server sent arrived, in order
    stats = page.evaluate("({received: bnmrtaStats.received, missed: bnmrtaStats.missed})")
    assert stats["received"] > 10 and stats["missed"] == 0
    assert errors == []
    result = run.wait(60)
    assert "T9" in result.completed
