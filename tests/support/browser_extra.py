"""More Playwright helpers: Mantine checkboxes, Viser file
downloads, and aiming the 3D camera from the server so a test can put the
mouse on a scene object (pinhole projection of world points to page pixels)."""
from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np

from tests.support.browser import LOAD_TIMEOUT_MS, button, click, wait_until


def choose(page, label: str, option: str) -> None:
    """Pick ``option`` in the Viser dropdown (a Mantine Select) labelled ``label``."""
    row = page.locator("div.mantine-Flex-root").filter(has=page.locator("label").get_by_text(label, exact=True))
    row.locator("input:not([type=hidden])").last.click()
    page.get_by_role("option", name=option, exact=True).click()


def checkbox(page, label: str):
    """The checkbox input of the Viser checkbox labelled ``label``."""
    row = page.locator("div.mantine-Flex-root").filter(has=page.locator("label").get_by_text(label, exact=True))
    return row.locator("input[type=checkbox]").last


def download_via(page, button_name: str, timeout_ms: int = 120_000):
    """Click a panel button that sends a file (saved at once); the Playwright Download."""
    with page.expect_download(timeout=timeout_ms) as info:
        click(button(page, button_name), timeout_ms)  # through the DOM (browser.click)
    return info.value


def only_client(panel):
    """The single connected Viser client of ``panel`` and its panel session."""
    assert wait_until(lambda: len(panel.server.get_clients()) == 1, 10.0)
    (client_id, client), = panel.server.get_clients().items()
    assert wait_until(lambda: panel.session(client_id) is not None and panel.session(client_id).admitted, 10.0)
    return client, panel.session(client_id)


def camera_reported(client) -> bool:
    """Whether the browser has sent its camera state at least once (Viser asserts on reads before that)."""
    try:
        return client.camera.update_timestamp > 0.0
    except AssertionError:
        return False


@dataclass(frozen=True)
class CameraPose:
    """A pinhole camera in the scene's world frame (m); ``fov_rad`` is vertical, as in Viser."""

    position: np.ndarray
    look_at: np.ndarray
    up: np.ndarray
    fov_rad: float

    def to_pixels(self, point_m, width_px: float, height_px: float) -> tuple[float, float]:
        """Pixel (x right, y down) of a world point in a viewport of ``width_px`` x ``height_px``.

        OpenCV-style camera axes (Viser's convention): +z forward to the
        look-at point, +x right, +y down; square pixels, principal point at
        the viewport's centre."""
        forward = self.look_at - self.position
        forward = forward / np.linalg.norm(forward)
        right = np.cross(forward, self.up)
        right = right / np.linalg.norm(right)
        down = np.cross(forward, right)
        d = np.asarray(point_m, dtype=float) - self.position
        depth = float(d @ forward)
        assert depth > 0, "the point is behind the camera"
        focal_px = 0.5 * height_px / np.tan(0.5 * self.fov_rad)
        return width_px / 2 + focal_px * float(d @ right) / depth, height_px / 2 + focal_px * float(d @ down) / depth


def aim_camera(client, target_m, offset_m, up=(0.0, 0.0, 1.0), fov_rad: float = 0.8) -> CameraPose:
    """Put ``client``'s camera at ``target_m + offset_m`` looking at ``target_m``."""
    assert wait_until(lambda: camera_reported(client), LOAD_TIMEOUT_MS / 1000), "the browser never sent its camera"
    target = np.asarray(target_m, dtype=float)
    pose = CameraPose(target + np.asarray(offset_m, dtype=float), target, np.asarray(up, dtype=float), fov_rad)
    camera = client.camera
    camera.up_direction = pose.up
    camera.fov = pose.fov_rad
    camera.position = pose.position  # shifts look_at along; set look_at after it
    camera.look_at = pose.look_at
    return pose


def scene_pixels(page, pose: CameraPose, point_m) -> tuple[float, float]:
    """Page coordinates (CSS px) of a world point in the panel's 3D canvas."""
    box = page.locator("canvas").first.bounding_box()
    x, y = pose.to_pixels(point_m, box["width"], box["height"])
    return box["x"] + x, box["y"] + y


def press_drag(page, start_xy, end_xy, steps: int = 3) -> None:
    """Hover, press at ``start_xy``, move to ``end_xy`` in ``steps`` mouse events; the button stays down.

    Few steps: with software WebGL each mouse event takes most of a second."""
    page.mouse.move(*start_xy)
    page.mouse.down()
    page.mouse.move(*end_xy, steps=steps)


@contextlib.contextmanager
def screenshot_on_failure(page, path):
    """Save a screenshot to ``path`` when the block fails (to see where the scene was drawn)."""
    try:
        yield
    except Exception:
        with contextlib.suppress(Exception):
            page.screenshot(path=str(path))
        raise
