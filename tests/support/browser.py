"""Playwright helpers for driving the panel in headless Chromium."""
from __future__ import annotations

import time
from pathlib import Path

LOAD_TIMEOUT_MS = 120_000  # a page on a loaded shared 2-core machine answers in tens of seconds
CHROMIUM = "/usr/bin/chromium"
ARTIFACTS = Path(__file__).resolve().parents[2] / "test-artifacts" / "ui"  # screenshots of the browser tests
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    # Two pages (two panel clients) run at once: keep the one behind from being throttled.
    "--disable-renderer-backgrounding",
    "--disable-background-timer-throttling",
    "--disable-backgrounding-occluded-windows",
]


def open_panel(context, url: str, timeout_ms: int = LOAD_TIMEOUT_MS):
    """A new page (a new Viser client) with the panel loaded."""
    page = context.new_page()
    page.set_default_timeout(LOAD_TIMEOUT_MS)
    page.goto(url, timeout=timeout_ms)
    page.get_by_text("Connecting...").wait_for(state="hidden", timeout=timeout_ms)
    return page


def button(page, name: str):
    return page.get_by_role("button", name=name, exact=True)


def wait_for_button(page, name: str, timeout_ms: int = LOAD_TIMEOUT_MS):
    b = button(page, name)
    b.wait_for(state="visible", timeout=timeout_ms)
    return b


def click(locator, timeout_ms: int = LOAD_TIMEOUT_MS) -> None:
    """Click through the DOM (a dispatched click event, as React handles it).

    A mouse click goes through the browser's input pipeline and waits for rendered frames; a page
    whose software-rendered 3D view gets a fraction of a core on a loaded machine answers it in
    minutes, a dispatched event in a second. The element must still be visible (Viser's own state)."""
    locator.wait_for(state="visible", timeout=timeout_ms)
    locator.dispatch_event("click", timeout=timeout_ms)


_SET_VALUE_JS = """(input, value) => {
  const setter = Object.getOwnPropertyDescriptor(HTMLInputElement.prototype, 'value').set;
  setter.call(input, value);
  input.dispatchEvent(new Event('input', {bubbles: true}));
  input.dispatchEvent(new Event('change', {bubbles: true}));
}"""


def type_into(locator, value: str, timeout_ms: int = LOAD_TIMEOUT_MS) -> None:
    """Set an input's text through the DOM as React sees typing (see ``click``)."""
    locator.wait_for(state="visible", timeout=timeout_ms)
    locator.evaluate(_SET_VALUE_JS, str(value))


def open_tab(page, name: str) -> None:
    tab = page.get_by_role("tab", name=name)
    tab.wait_for(state="visible", timeout=LOAD_TIMEOUT_MS)
    for event in ("pointerdown", "mousedown", "pointerup", "mouseup", "click"):  # Viser's tabs act on the press
        tab.dispatch_event(event, {"button": 0, "isPrimary": True})
    page.locator(f'[role=tab][aria-selected=true][title="{name}"]').wait_for(timeout=LOAD_TIMEOUT_MS)


def field(page, label: str):
    """The input next to a Viser label (Viser's <label for> does not match the input's id)."""
    row = page.locator("div.mantine-Flex-root").filter(has=page.locator("label").get_by_text(label, exact=True))
    return row.locator("input").last


def sign_in(page, token: str) -> None:
    type_into(field(page, "Access token"), token)
    click(button(page, "Sign in"))


def take_control(page) -> None:
    click(button(page, "Take control"))
    wait_for_button(page, "Release control", timeout_ms=LOAD_TIMEOUT_MS)


def fill_number(page, label: str, value: float) -> None:
    box = field(page, label)
    box.fill(str(value))
    box.press("Enter")


def confirm_motion(page) -> None:
    page.get_by_text("trajectory length").wait_for(timeout=LOAD_TIMEOUT_MS)
    click(button(page, "Confirm motion"))


def wait_until(predicate, timeout_s: float = 20.0, interval_s: float = 0.05) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(interval_s)
    return predicate()
