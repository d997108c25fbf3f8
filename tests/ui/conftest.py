"""Fixtures for the panel tests: the fake appliance, a panel on an ephemeral
loopback port, and headless Chromium (Debian's /usr/bin/chromium) through
Playwright."""
import shutil
import tempfile

import pytest

from tests.support.browser import ARTIFACTS, CHROMIUM, CHROMIUM_ARGS
from tests.support.fake_appliance import FakeAppliance
from ui.panel import Panel


@pytest.fixture
def fake_api():
    api = FakeAppliance()
    yield api
    api.close()


@pytest.fixture
def panel_factory(tmp_path):
    panels = []

    def make(api, **kwargs):
        kwargs.setdefault("port", 0)
        kwargs.setdefault("data_dir", tmp_path)
        kwargs.setdefault("print_fn", lambda *_a: None)
        p = Panel(api, **kwargs).start()
        panels.append(p)
        return p

    yield make
    for p in panels:
        p.stop()


@pytest.fixture(scope="session")
def browser_context_factory():
    if shutil.which(CHROMIUM) is None:
        pytest.skip(f"{CHROMIUM} is not installed (apt install chromium)")
    from playwright.sync_api import sync_playwright

    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as pw:
        profile = tempfile.mkdtemp(prefix="panel-chromium-")
        context = pw.chromium.launch_persistent_context(
            profile,
            executable_path=CHROMIUM,
            args=CHROMIUM_ARGS,
            headless=True,
            viewport={"width": 1400, "height": 900},
        )
        yield context
        context.close()
        shutil.rmtree(profile, ignore_errors=True)
