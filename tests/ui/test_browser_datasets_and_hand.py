"""Browser tests (headless Chromium, FAKE appliance) of the Datasets tab's
export and download, and of the draggable hand in the 3D view."""
import csv
import io
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from tests.support.browser import (ARTIFACTS, button, confirm_motion, open_panel, open_tab, take_control, wait_for_button,
                                   wait_until)
from tests.support.browser_extra import (
    aim_camera,
    checkbox,
    choose,
    download_via,
    only_client,
    press_drag,
    scene_pixels,
    screenshot_on_failure,
)
from ui.tab_demos import HAND_N_PER_M

HAND_BOX = "Teach with the hand (emulator)"
CAMERA_OFFSET_M = (0.0, -0.6, 0.2)  # look at the handle from -y, a little from above: x runs right, z up on screen
GRAB_M = 0.08  # press on a translation arrow this far from the gizmo's centre (the arrows are 0.15 m long)


def record_episode(api, name: str, seconds: float = 0.25) -> int:
    """A short demonstration recorded straight through the fake appliance (200 Hz samples)."""
    eid = api.start_recording(name, "planing", "A")
    time.sleep(seconds)
    api.stop_recording()
    return eid


def episode_label(api, eid: int) -> str:
    info = next(e for e in api.episodes() if e.episode_id == eid)
    return f"{info.episode_id}: {info.name} ({info.kind})"


# --- Datasets tab


def test_csv_export_of_the_chosen_episode_downloads_the_exported_file(fake_api, panel_factory, browser_context_factory, tmp_path):
    skipped = record_episode(fake_api, "alpha")
    chosen = record_episode(fake_api, "beta")
    panel = panel_factory(fake_api)
    page = open_panel(browser_context_factory, panel.url)
    try:
        take_control(page)
        open_tab(page, "Datasets")
        assert button(page, "Download export").is_disabled()  # nothing exported yet
        page.get_by_text(episode_label(fake_api, skipped), exact=True).click()
        assert wait_until(lambda: not checkbox(page, episode_label(fake_api, skipped)).is_checked(), 5.0)
        assert checkbox(page, episode_label(fake_api, chosen)).is_checked()
        choose(page, "Format", "csv")
        button(page, "Export").click()
        page.get_by_text("exported 1 episode(s) to").wait_for(timeout=20_000)
        assert ("export", "csv", [chosen]) in fake_api.calls

        on_disk = list((tmp_path / "exports").glob("csv-*/export.csv"))
        assert len(on_disk) == 1, on_disk
        assert page.get_by_text(str(on_disk[0])).count() == 1  # the result names the file

        download = download_via(page, "Download export")
        assert download.suggested_filename == "export.csv"
        got = Path(download.path()).read_bytes()
        assert got == on_disk[0].read_bytes()

        rows = list(csv.DictReader(io.StringIO(got.decode())))
        arrays = fake_api.episode_arrays(chosen)
        assert len(rows) == len(arrays["t_s"]) > 10
        assert {int(r["episode_id"]) for r in rows} == {chosen}
        np.testing.assert_allclose([float(r["t_s"]) for r in rows], arrays["t_s"], atol=1e-4)
        np.testing.assert_allclose([float(r["fz_n"]) for r in rows], arrays["wrench_ft_base"][:, 2], atol=1e-3)
    finally:
        page.close()


def test_a_directory_export_downloads_as_a_zip_of_its_tree(fake_api, panel_factory, browser_context_factory, monkeypatch):
    eid = record_episode(fake_api, "gamma")
    tree = {
        "meta/info.json": b'{"codebase_version": "v2.1", "fps": 200}',
        "data/chunk-000/episode_000000.parquet": bytes(range(256)) * 4,
        "videos/chunk-000/top/episode_000000.mp4": b"\x00\x00\x00\x18ftypmp42" + b"\x01" * 500,
    }

    def export_directory(fmt, out_dir, episode_ids, progress=None):
        """Stands in for a LeRobot export, which writes a dataset directory."""
        fake_api.calls.append(("export", fmt, list(episode_ids)))
        root = Path(out_dir) / "skill_dataset"
        for rel, content in tree.items():
            (root / rel).parent.mkdir(parents=True, exist_ok=True)
            (root / rel).write_bytes(content)
        if progress:
            progress(1.0, "written")
        return str(root)

    monkeypatch.setattr(fake_api, "export", export_directory)
    panel = panel_factory(fake_api)
    page = open_panel(browser_context_factory, panel.url)
    try:
        take_control(page)
        open_tab(page, "Datasets")
        button(page, "Export").click()  # the format defaults to lerobot
        page.get_by_text("exported 1 episode(s) to").wait_for(timeout=20_000)
        assert ("export", "lerobot", [eid]) in fake_api.calls

        download = download_via(page, "Download export")
        with zipfile.ZipFile(Path(download.path())) as z:
            assert sorted(z.namelist()) == sorted(f"skill_dataset/{rel}" for rel in tree)
            for rel, content in tree.items():
                assert z.read(f"skill_dataset/{rel}") == content
    finally:
        page.close()


def test_export_is_disabled_without_control(fake_api, panel_factory, browser_context_factory):
    record_episode(fake_api, "delta")
    panel = panel_factory(fake_api)
    page = open_panel(browser_context_factory, panel.url)
    try:
        wait_for_button(page, "Take control")
        open_tab(page, "Datasets")
        export = wait_for_button(page, "Export")
        assert export.is_disabled()
        export.click(force=True)  # a click on the disabled button goes nowhere
        time.sleep(0.5)
        assert not [c for c in fake_api.calls if c[0] == "export"]
        assert page.get_by_text("exported").count() == 0
        take_control(page)
        assert wait_until(lambda: export.is_enabled(), 10.0)
    finally:
        page.close()


# --- the draggable hand


def show_hand(page, panel):
    """Tick the hand checkbox; the client, its session and the gizmo, once shown."""
    client, session = only_client(panel)
    open_tab(page, "Demonstrations")
    page.get_by_text(HAND_BOX, exact=True).click()
    gizmo = client.scene.get_handle_by_name("/hand")
    assert gizmo is not None and wait_until(lambda: gizmo.visible, 10.0)
    handle_m = session.view.arm.site_pose("handle")[0]
    assert wait_until(lambda: np.allclose(gizmo.position, handle_m, atol=1e-3), 5.0), (gizmo.position, handle_m)
    return client, session, gizmo


def pushes(api, since: int = 0) -> list[np.ndarray]:
    return [c[1] for c in api.calls[since:] if c[0] == "push_hand"]


def drag_hand(page, client, gizmo, axis: int, offset_m: float) -> np.ndarray:
    """Aim the camera at the gizmo, press on its ``axis`` arrow and move the mouse ``offset_m`` along it.

    The button stays down; returns the world direction of the drag."""
    centre = np.asarray(gizmo.position, dtype=float).copy()
    pose = aim_camera(client, centre, CAMERA_OFFSET_M)
    time.sleep(0.6)  # the browser applies the camera and renders
    direction = np.eye(3)[axis] * np.sign(offset_m)
    start = scene_pixels(page, pose, centre + GRAB_M * np.eye(3)[axis])
    end = scene_pixels(page, pose, centre + (GRAB_M + offset_m) * np.eye(3)[axis])
    press_drag(page, start, end)
    return direction


def assert_pushes_along(forces: list[np.ndarray], direction: np.ndarray, expected_n: float) -> None:
    moving = [f for f in forces if np.linalg.norm(f) > 0.5]
    assert moving, forces
    for f in moving:
        assert float(f @ direction) / np.linalg.norm(f) > 0.99, (f, direction)  # along the dragged arrow
        assert np.linalg.norm(f) < 1.25 * expected_n, (f, expected_n)


def test_dragging_the_hand_in_teach_mode_pushes_along_the_drag_and_zero_on_release(fake_api, panel_factory, browser_context_factory):
    panel = panel_factory(fake_api)
    page = open_panel(browser_context_factory, panel.url)
    try:
        take_control(page)
        open_tab(page, "Robot")
        button(page, "Teach").click()
        confirm_motion(page)
        assert wait_until(lambda: fake_api.link_status().mode == "teach", 10.0)
        client, session, gizmo = show_hand(page, panel)

        for axis, offset_m in ((0, 0.04), (2, -0.03)):  # 4 cm along +x, then 3 cm down
            before = len(fake_api.calls)
            expected_n = HAND_N_PER_M * abs(offset_m)
            with screenshot_on_failure(page, ARTIFACTS / f"fake_hand_drag_axis{axis}_failed.png"):
                direction = drag_hand(page, client, gizmo, axis, offset_m)
                reached = wait_until(
                    lambda: any(abs(float(f @ direction) - expected_n) < 0.2 * expected_n for f in pushes(fake_api, before)), 5.0
                )
                during = pushes(fake_api, before)
                assert reached, f"no push of about {expected_n} N along {direction} while dragging: {during}"
            assert_pushes_along(during, direction, expected_n)
            assert np.linalg.norm(fake_api.live_state().wrench_base[:3]) > 0.5  # the arm feels the hand

            page.mouse.up()
            assert wait_until(lambda: np.linalg.norm(pushes(fake_api, before)[-1]) == 0.0, 5.0), pushes(fake_api, before)[-3:]
            time.sleep(0.3)  # a late update must not push again after the release
            after = pushes(fake_api, before)
            assert np.linalg.norm(after[-1]) == 0.0, after[-3:]
            assert np.allclose(fake_api.live_state().wrench_base[:3], 0.0)
            # released, the gizmo goes back to following the plate's handle
            assert wait_until(lambda: np.allclose(gizmo.position, session.view.arm.site_pose("handle")[0], atol=1e-3), 3.0)
    finally:
        page.close()


def test_the_hand_does_not_push_the_arm_outside_teach_mode(fake_api, panel_factory, browser_context_factory):
    panel = panel_factory(fake_api)
    page = open_panel(browser_context_factory, panel.url)
    try:
        take_control(page)
        assert fake_api.link_status().mode == "monitor"
        client, _session, gizmo = show_hand(page, panel)
        q_before = fake_api.live_state().q_rad.copy()
        before = len(fake_api.calls)

        drag_hand(page, client, gizmo, 0, 0.04)
        time.sleep(0.5)
        assert np.allclose(fake_api.live_state().wrench_base[:3], 0.0)
        assert np.allclose(fake_api.live_state().q_rad, q_before)
        page.mouse.up()
        time.sleep(0.3)
        assert np.allclose(fake_api.live_state().q_rad, q_before)
        assert not [f for f in pushes(fake_api, before) if np.linalg.norm(f) > 0.0]  # refused before the API
        # told once the drag ends (Viser drops notifications sent while a gizmo is dragged)
        page.get_by_text("teach mode only").first.wait_for(timeout=10_000)

        # The same drag in teach mode does push: the refusal above was the mode's, not a missed gizmo.
        fake_api.set_mode("teach")
        before_teach = len(fake_api.calls)
        with screenshot_on_failure(page, ARTIFACTS / "fake_hand_drag_teach_failed.png"):
            direction = drag_hand(page, client, gizmo, 0, 0.04)
            assert wait_until(lambda: any(float(f @ direction) > 1.0 for f in pushes(fake_api, before_teach)), 5.0)
        page.mouse.up()
        assert wait_until(lambda: np.linalg.norm(pushes(fake_api, before_teach)[-1]) == 0.0, 5.0)

    finally:
        page.close()
