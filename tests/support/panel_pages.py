"""Reading the panel's page the way an operator sees it: texts, enabled buttons, the plots' pixels."""
from __future__ import annotations

import numpy as np

from tests.support.browser import button, click, type_into, wait_until


def text_of(page, css: str) -> str:
    return " ".join(page.locator(css).all_inner_texts())


def event_log_text(page) -> str:
    return text_of(page, ".event-log")


def wait_text(page, text: str, timeout_ms: int = 60_000) -> None:
    """Wait until ``text`` is shown. Only visible matches count: a hidden tab, or the mounted but
    closed option list of a dropdown, may hold the same text earlier in the page."""
    page.get_by_text(text).filter(visible=True).first.wait_for(timeout=timeout_ms)


def disabled(page, name: str) -> bool:
    return button(page, name).first.is_disabled()


def _row(page, label: str):
    """The visible Viser row labelled ``label`` (hidden tabs hold rows with the same label)."""
    return page.locator("div.mantine-Flex-root:visible").filter(has=page.locator("label").get_by_text(label, exact=True))


def field(page, label: str):
    return _row(page, label).locator("input").last


def choose(page, label: str, option: str) -> None:
    """Pick ``option`` in the visible Viser dropdown labelled ``label`` (nothing to do when it shows it)."""
    box = _row(page, label).locator("input:not([type=hidden])").last
    box.wait_for(state="visible")
    if box.input_value() == option:
        return
    # Viser's dropdown is a searchable Mantine Select: it opens on focus; a dispatched click alone
    # does not open it. Blur first so that the focus event fires even when it still has the focus.
    box.evaluate("input => input.blur()")
    box.focus()
    click(page.get_by_role("option", name=option, exact=True))


THROTTLE_FLUSH_JS = "() => new Promise(done => setTimeout(done, 120))"


def fill_text(page, label: str, value: str) -> None:
    """Type ``value`` into the field ``label``, then let the page send it: Viser sends input values
    through a 50 ms throttle, and a button click sent sooner overtakes it (the server would act on
    the old value). The wait is a timer in the page itself, queued after the throttle's."""
    type_into(field(page, label), value)
    page.evaluate(THROTTLE_FLUSH_JS)


_RED_COLUMNS_JS = """(title) => {
  const plot = [...document.querySelectorAll('.uplot')]
    .find(p => (p.querySelector('.u-title') || {}).textContent === title);
  if (!plot) return null;
  const canvas = plot.querySelector('canvas'), over = plot.querySelector('.u-over');
  const c = canvas.getBoundingClientRect(), r = over.getBoundingClientRect();
  const scale = canvas.width / c.width;
  const x0 = Math.round((r.left - c.left) * scale), y0 = Math.round((r.top - c.top) * scale);
  const w = Math.round(r.width * scale), h = Math.round(r.height * scale);
  const px = canvas.getContext('2d').getImageData(x0, y0, w, h).data;
  const columns = new Array(w).fill(false);
  for (let y = 0; y < h; y++) for (let x = 0; x < w; x++) {
    const i = 4 * (y * w + x);
    if (px[i + 3] > 100 && px[i] > 170 && px[i + 1] < 110 && px[i + 2] < 110) columns[x] = true;
  }
  return columns;
}"""


def red_columns(page, title: str) -> np.ndarray:
    """For each pixel column of the data area of the plot titled ``title``: does it hold a red point?

    Read from the plot's own 2D canvas in the page (a page screenshot would wait for the
    software-rendered 3D view, seconds on a loaded machine)."""
    columns = page.evaluate(_RED_COLUMNS_JS, title)
    assert columns is not None, f"no plot titled {title!r}"
    return np.array(columns, dtype=bool)


def red_extent(columns: np.ndarray) -> tuple[float, float] | None:
    """(first, last) red column as a fraction of the width (0 left, 1 right); None without red."""
    where = np.flatnonzero(columns)
    if len(where) == 0:
        return None
    return where[0] / len(columns), where[-1] / len(columns)


def wait_enabled(page, name: str, enabled: bool = True, timeout_s: float = 10.0) -> bool:
    return wait_until(lambda: button(page, name).first.is_enabled() == enabled, timeout_s)


def press(page, name: str, timeout_ms: int = 120_000) -> None:
    """Click the button ``name`` once it is visible and enabled (browser.click: through the DOM)."""
    target = button(page, name).first
    target.wait_for(state="visible", timeout=timeout_ms)
    assert wait_until(target.is_enabled, timeout_ms / 1000.0), f"{name!r} stays disabled"
    click(target, timeout_ms)
