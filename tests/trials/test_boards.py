"""The boards an operator names (appliance/trials/boards.py) and the registration's geometry."""
import numpy as np
import pytest

from appliance.api import BoardFrame
from appliance.trials.board_registration import (RegistrationRefused, board_frame_from_contacts, frame_from_corners,
                                                 with_extent)
from appliance.trials.boards import BOARDS, UnknownBoard, board_spec, typical_stroke_samples
from appliance.trials.stroke_runner import simulated_demonstration
from sim.planing import BOARD_PRESETS, typical_demo_stroke
from sim.planing.demo_profile import DEMO_STROKES


def test_the_emulated_lab_clamps_the_boards_the_operator_names():
    assert set(BOARDS) == set(BOARD_PRESETS)
    for name, spec in BOARDS.items():
        physical = BOARD_PRESETS[name]
        assert (spec.length_m, spec.width_m, spec.moisture_pct, spec.blade_projection_mm) == (
            physical.length_m, physical.width_m, physical.moisture_pct, physical.blade_projection_mm)
        assert spec.wood == physical.species.name
        demo = DEMO_STROKES[name]
        assert (spec.stroke.start_along_m, spec.stroke.travel_m, spec.stroke.duration_s, spec.stroke.peak_force_n) == (
            demo.start_along_m, demo.travel_m, demo.duration_s, demo.peak_force_n)
        t, along, force = typical_stroke_samples(spec)
        sim = typical_demo_stroke(name)
        assert np.allclose(t, sim.time_s) and np.allclose(along, sim.along_m) and np.allclose(force, sim.normal_force_n)


def test_unknown_board_names_the_known_ones():
    assert board_spec(" b ").name == "B"
    with pytest.raises(UnknownBoard, match="choose one of A, B, C, D"):
        board_spec("Z")


def test_the_simulated_demonstration_plays_the_boards_typical_stroke():
    demo = simulated_demonstration("A", seed=3)
    spec = board_spec("A")
    travel = demo["position_m"][-1, 0] - demo["position_m"][0, 0]
    assert travel == pytest.approx(spec.stroke.travel_m, abs=1e-9)
    assert demo["normal_force_n"].max() == pytest.approx(spec.stroke.peak_force_n, rel=0.15)


def level_frame(length=0.58, width=0.26) -> BoardFrame:
    contacts = np.array([[0.55, 0.0, 0.03], [0.55, 0.15, 0.03], [0.63, -0.15, 0.03], [0.47, -0.15, 0.03]])
    return board_frame_from_contacts(contacts, np.array([0.0, 1.0, 0.0]), length, width)


def test_contacts_give_a_level_frame_with_the_nominal_size_centred_on_the_first():
    frame = level_frame()
    assert np.allclose(frame.up_axis, [0, 0, 1]) and np.allclose(frame.along_axis, [0, 1, 0])
    assert np.allclose(frame.origin_m, [0.55, -0.29, 0.03]) and frame.tilt_deg < 1e-6


def test_a_tilted_or_uneven_board_is_refused():
    toe = np.array([0.0, 1.0, 0.0])
    tilted = np.array([[0.0, 0.0, 0.0], [0.0, 0.15, 0.02], [0.08, -0.15, -0.02], [-0.08, -0.15, -0.02]])
    with pytest.raises(RegistrationRefused, match="tilted"):
        board_frame_from_contacts(tilted, toe, 0.58, 0.26)
    uneven = np.array([[0.0, 0.0, 0.0], [0.0, 0.15, 0.0], [0.08, -0.15, 0.01], [-0.08, -0.15, 0.0]])  # residuals ~2.5 mm
    with pytest.raises(RegistrationRefused, match="not flat"):
        board_frame_from_contacts(uneven, toe, 0.58, 0.26)


def test_edges_and_corners_set_the_extent():
    frame = level_frame()
    probed = with_extent(frame, np.array([0.55, 0.0, 0.05]), near_m=0.28, far_m=0.30, right_m=0.12, left_m=0.14)
    # across = up x along = -x: the left edge (+across) toward -x
    assert probed.length_m == pytest.approx(0.58) and probed.width_m == pytest.approx(0.26)
    assert np.allclose(probed.origin_m, [0.55 - 0.01, -0.28, 0.03])
    taught = frame_from_corners(frame, np.array([[0.68, -0.29, 0.035], [0.42, 0.29, 0.031]]))
    assert taught.length_m == pytest.approx(0.58) and taught.width_m == pytest.approx(0.26)
    assert np.allclose(taught.origin_m, [0.55, -0.29, 0.03])
    with pytest.raises(RegistrationRefused, match="opposite corners"):
        frame_from_corners(frame, np.array([[0.68, -0.29, 0.03], [0.68, 0.29, 0.03]]))
