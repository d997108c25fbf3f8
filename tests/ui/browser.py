"""Playwright helpers for driving the panel in headless Chromium."""
from __future__ import annotations

import time

LOAD_TIMEOUT_MS = 60_000


def open_panel(context, url: str):
    """A new page (a new Viser client) with the panel loaded."""
    page = context.new_page()
    page.goto(url)
    page.get_by_text("Connecting...").wait_for(state="hidden", timeout=LOAD_TIMEOUT_MS)
    return page


def button(page, name: str):
    return page.get_by_role("button", name=name, exact=True)


def wait_for_button(page, name: str, timeout_ms: int = LOAD_TIMEOUT_MS):
    b = button(page, name)
    b.wait_for(state="visible", timeout=timeout_ms)
    return b


def open_tab(page, name: str) -> None:
    page.get_by_role("tab", name=name).click()


def field(page, label: str):
    """The input next to a Viser label (Viser's <label for> does not match the input's id)."""
    row = page.locator("div.mantine-Flex-root").filter(has=page.locator("label").get_by_text(label, exact=True))
    return row.locator("input").last


def sign_in(page, token: str) -> None:
    field(page, "Access token").fill(token)
    button(page, "Sign in").click()


def take_control(page) -> None:
    # force: no wait for a "stable" box, which takes seconds in a software-rendered page on a loaded machine
    wait_for_button(page, "Take control").click(timeout=LOAD_TIMEOUT_MS, force=True)
    wait_for_button(page, "Release control", timeout_ms=LOAD_TIMEOUT_MS)


def fill_number(page, label: str, value: float) -> None:
    box = field(page, label)
    box.fill(str(value))
    box.press("Enter")


def confirm_motion(page) -> None:
    page.get_by_text("trajectory length").wait_for(timeout=LOAD_TIMEOUT_MS)
    wait_for_button(page, "Confirm motion").click(force=True, timeout=LOAD_TIMEOUT_MS)


def wait_until(predicate, timeout_s: float = 20.0, interval_s: float = 0.05) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(interval_s)
    return predicate()
