"""The cutting model inside the emulator's physics: a commanded stroke on the MuJoCo board cuts chips,
the board keeps its surface between strokes, the scale weighs the chips, bad requests are refused."""
import numpy as np
import pytest

from sim.arm_physics import CART_IMP, ArmPhysics
from sim.planing import PlaningInputError, demo_spec, preset, typical_demo_stroke
from sim.planing_emulation import (BoardPlacement, PlaningEmulation, PlaningEmulationError, StrokeState,
                                   handle_planing_request)


def _frame(x, y, z):
    f = np.zeros(12)
    f[[0, 5, 10]] = 1.0
    f[3], f[7], f[11] = x, y, z
    return f


def commanded_stroke(physics, emulation, board, force_scale=1.0, begin=True, **begin_args):
    """Seat the plane at the stroke start, run the typical stroke's force profile in Cartesian impedance, lift."""
    spec = demo_spec(board)
    y_near = -preset(board).length_m / 2
    cmd = {"cart_pos": np.zeros(12), "cart_stiffness": np.array([4000, 4000, 2000, 200, 200, 200.0]),
           "cart_damping": np.full(6, 0.7), "add_tcp_ft": np.zeros(6)}
    start = physics.tcp_pose()[:3, 3].copy()
    y0 = y_near + spec.start_along_m
    for k in range(800):
        s = min(k / 600, 1.0)
        s = s**3 * (10 - 15 * s + 6 * s * s)
        cmd["cart_pos"] = _frame(0.55, start[1] + (y0 - start[1]) * s, start[2] + (0.029 - start[2]) * s)
        physics.step(cmd, CART_IMP)
    if begin:
        emulation.begin(board, **begin_args)
    stroke = typical_demo_stroke(board)
    cmd["cart_stiffness"] = np.array([4000, 4000, 0, 200, 200, 200.0])
    for i in range(stroke.time_s.size + 100):
        j = min(i, stroke.time_s.size - 1)
        cmd["cart_pos"] = _frame(0.55, y_near + stroke.along_m[j], 0.03)
        cmd["add_tcp_ft"][2] = -force_scale * stroke.normal_force_n[j]
        if emulation.active:
            emulation.before_cycle()
        physics.step(cmd, CART_IMP)
    cmd["cart_stiffness"] = np.array([4000, 4000, 2000, 200, 200, 200.0])
    cmd["add_tcp_ft"][:] = 0.0
    cmd["cart_pos"] = _frame(0.55, physics.tcp_pose()[1, 3], 0.08)
    for _ in range(300):
        if emulation.active:
            emulation.before_cycle()
        physics.step(cmd, CART_IMP)


@pytest.fixture()
def bench():
    physics = ArmPhysics("planing")
    return physics, PlaningEmulation(physics, scale_seed=3)


def test_placement_reads_the_scene_board():
    placement = BoardPlacement.from_physics(ArmPhysics("planing"))
    assert placement.length_m == pytest.approx(0.58) and placement.width_m == pytest.approx(0.26)
    np.testing.assert_allclose(placement.along_axis, [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(placement.up_axis, [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(placement.centre_m, [0.55, 0.0, 0.03], atol=1e-12)


def test_a_commanded_stroke_cuts_chips_of_the_thesis_order_and_ends_at_lift_off(bench):
    physics, emulation = bench
    commanded_stroke(physics, emulation, "B", seed=0)
    assert emulation.state is StrokeState.FINISHED  # ended by the lift, not by a request
    result = emulation.end()
    # the plane may dig in and stall where it slows down at the very end, not before
    assert result["outcome"] == "cut" or result["stall_position_m"] > 0.3
    assert 0.1 <= result["chips_mass_g"] <= 1.5
    assert result["cut_length_m"] > 0.2  # cut along most of the 0.30 m travel
    assert 1.0 <= result["duration_s"] <= 2.5
    assert result["max_along_m"] - result["start_along_m"] > 0.25
    reading = emulation.read_scale_g()
    assert abs(reading - result["chips_mass_g"]) <= 0.03  # 0.01 g resolution, 0.005 g noise
    state = emulation.board_state()
    assert state["strokes_cut"] == 1 and state["max_removed_depth_mm"] > 0.02
    assert state["removed_volume_mm3"] == pytest.approx(result["removed_volume_mm3"] / (1 - 0.04), rel=0.05)


def test_the_board_keeps_its_surface_across_strokes_until_a_fresh_one_is_asked(bench, tmp_path):
    physics, emulation = bench
    commanded_stroke(physics, emulation, "D", seed=4)
    first = emulation.board_state()
    saved = tmp_path / "board.npz"
    emulation.save_board(str(saved))
    commanded_stroke(physics, emulation, "D", seed=4)
    second = emulation.board_state()
    assert second["strokes_cut"] == 2
    assert second["removed_volume_mm3"] > first["removed_volume_mm3"]
    # a new emulator process restores the saved surface
    other = PlaningEmulation(ArmPhysics("planing"))
    restored = other.begin("D", seed=4, state_path=str(saved))
    assert restored["strokes_cut"] == 1
    assert restored["removed_volume_mm3"] == pytest.approx(first["removed_volume_mm3"])
    fresh = emulation.begin("D", seed=4, fresh_board=True)
    assert fresh["strokes_cut"] == 0 and fresh["removed_volume_mm3"] == 0.0


def test_pressing_harder_through_the_physics_removes_more(bench):
    physics, emulation = bench
    commanded_stroke(physics, emulation, "C", force_scale=0.6, seed=1, stroke_seed=5)
    light = emulation.end()["chips_mass_g"]
    commanded_stroke(physics, emulation, "C", force_scale=1.0, seed=2, stroke_seed=5)
    firm = emulation.end()["chips_mass_g"]
    assert firm > 1.3 * light > 0.0


def test_a_stroke_that_never_touches_the_board_weighs_nothing(bench):
    physics, emulation = bench
    emulation.begin("A")
    for _ in range(50):
        emulation.before_cycle()
        physics.step({"cart_pos": physics.tcp_pose()[:3].reshape(12), "cart_stiffness": np.full(6, 200.0),
                      "cart_damping": np.full(6, 0.7), "add_tcp_ft": np.zeros(6)}, CART_IMP)
    assert emulation.state is StrokeState.ARMED
    result = emulation.end()
    assert result["outcome"] == "no_contact" and result["chips_mass_g"] == 0.0
    assert emulation.read_scale_g() <= 0.02  # reading noise of an empty pan


def test_bad_requests_are_refused_with_a_message(bench):
    _, emulation = bench
    with pytest.raises(PlaningEmulationError, match="planing_begin first"):
        emulation.end()
    with pytest.raises(PlaningInputError, match="nothing on the scale"):
        emulation.read_scale_g()
    with pytest.raises(PlaningInputError, match="unknown board preset 'E'"):
        handle_planing_request(emulation, "planing_begin", {"board": "E"})
    with pytest.raises(PlaningEmulationError, match='string "board"'):
        handle_planing_request(emulation, "planing_begin", {})
    with pytest.raises(PlaningEmulationError, match="seed must be an integer"):
        handle_planing_request(emulation, "planing_begin", {"board": "A", "seed": 1.5})
    with pytest.raises(PlaningInputError, match="blade projection"):
        handle_planing_request(emulation, "planing_begin", {"board": "A", "blade_projection_mm": 3.0})
    with pytest.raises(PlaningEmulationError, match='string "path"'):
        handle_planing_request(emulation, "board_save", {})
    assert emulation.state is StrokeState.IDLE


def test_a_bare_scene_has_no_board():
    with pytest.raises(PlaningEmulationError, match="no board"):
        PlaningEmulation(ArmPhysics("bare"))


def test_the_emulator_serves_exactly_the_planing_ops():
    from sim import planing_emulation
    from sim.emulator import control_ops

    assert [op for op in control_ops.CONTROL_OPS if op.startswith(("planing_", "scale_", "board_"))] == list(
        planing_emulation.PLANING_OPS)


def test_a_plane_pressed_at_rest_keeps_the_force_it_had_until_it_moves(bench):
    """The depth of cut follows the force over the blade's travel: pressing 35 N on a plane at rest does not
    dig the blade in (a stroke whose force rises before its motion would otherwise jam at once)."""
    physics, emulation = bench
    board = "B"
    y0 = -preset(board).length_m / 2 + demo_spec(board).start_along_m
    cmd = {"cart_pos": np.zeros(12), "cart_stiffness": np.array([4000, 4000, 2000, 200, 200, 200.0]),
           "cart_damping": np.full(6, 0.7), "add_tcp_ft": np.zeros(6)}
    start = physics.tcp_pose()[:3, 3].copy()
    for k in range(800):
        s = min(k / 600, 1.0)
        s = s**3 * (10 - 15 * s + 6 * s * s)
        cmd["cart_pos"] = _frame(0.55, start[1] + (y0 - start[1]) * s, start[2] + (0.029 - start[2]) * s)
        physics.step(cmd, CART_IMP)
    emulation.begin(board, stroke_seed=1)
    cmd["cart_stiffness"] = np.array([4000, 4000, 0, 200, 200, 200.0])
    contact = []
    for k in range(400):  # the setpoint stays put while the pressing force ramps to 35 N
        cmd["add_tcp_ft"][2] = -35.0 * min(k / 200, 1.0)
        emulation.before_cycle()
        physics.step(cmd, CART_IMP)
        contact.append(physics.contact_normal_force_n())
    assert np.mean(contact[-100:]) > 30.0  # the board does carry the push
    assert emulation.state is StrokeState.CUTTING and not emulation._stroke.online_jammed
    seen = emulation._n[:emulation._count]
    assert seen.max() < 0.2 * np.mean(contact[-100:])  # the blade has not travelled: the force barely reached it
