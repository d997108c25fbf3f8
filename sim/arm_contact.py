"""Every force on the emulated arm besides its drives: contacts, the sole's friction, hand pushes.

Contact: MuJoCo gives the sole-on-board normal force; the sliding friction
(Coulomb, mu from the MJCF) is applied here at the tcp, because MuJoCo's own
soft friction makes a sliding sole hop. Pushes (``apply``) are persistent
world-frame wrenches at sites, as a person's hand on the arm. The F/T sensor
and the external-torque estimate (``external_joint_torques``) see all of them
like any contact force.

Per step: ``before_step`` writes the pushes and the friction into
xfrc_applied (they share the plane body's row), MuJoCo steps, then
``collect_contacts`` reads the solved contact forces. Three-vectors are Python
floats here: cheaper than numpy calls at this size.
"""
from __future__ import annotations

import math
from typing import Callable, NamedTuple

import mujoco
import numpy as np

from sim.arm_scene import ArmPhysicsError
from sim.kinematics import JOINT_COUNT

#: Below this sliding speed the sole's Coulomb friction fades into viscous (m/s).
SOLE_FRICTION_V_EPS_M_S = 0.005


class _Push(NamedTuple):
    """A persistent external wrench at a site, with views of where it acts."""

    force: np.ndarray  # world frame, N
    torque: np.ndarray  # world frame, Nm
    force_list: list[float]  # the same as Python floats, for the per-step body force
    torque_list: list[float]
    site_xpos: np.ndarray
    body: int
    body_com: np.ndarray
    body_xfrc: np.ndarray


class ExternalForces:
    """Contacts, sole friction and pushes of one MjModel/MjData (see the module docstring).

    ``jacp`` is the world-frame linear tcp Jacobian (3, 7) and ``fresh_jacobians``
    the owner's call that makes it current; ``dt_s`` the physics step.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, tcp_site: int, ft_body: int,
                 jacp: np.ndarray, fresh_jacobians: Callable[[], None], dt_s: float) -> None:
        m, d = model, data
        self._model, self._data = m, d
        self._jacp, self._fresh_jacobians = jacp, fresh_jacobians
        self._dt = float(dt_s)
        self._qvel = d.qvel
        self._tcp_xpos = d.site_xpos[tcp_site]
        # Geom pairs (as geom1 * ngeom + geom2) of the tool below the sensor and the board.
        is_plane = np.isin(m.geom_bodyid, [m.body("hand_plane").id, ft_body])
        board = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "board")  # -1: no board
        pair_table = np.zeros((m.ngeom, m.ngeom), dtype=bool)
        if board >= 0:
            pair_table[board, is_plane] = pair_table[is_plane, board] = True
        self._board = board
        self._has_board = board >= 0
        self.plane_body = m.body("hand_plane").id
        self._plane_board_keys = frozenset(np.flatnonzero(pair_table.reshape(-1)).tolist())
        self._geom_pair_key = np.array([m.ngeom, 1], dtype=np.int32)
        n = JOINT_COUNT
        self._tau_contact = np.zeros(n)
        self._tau_push = np.zeros(n)
        self._tau_friction = np.zeros(n)
        self._friction_applied = False
        self._minv_jp_sole = np.zeros((3, n))
        self._sole_inverse_mass = np.zeros((3, 3))  # J M^-1 J^T of the tcp's linear motion
        self._sole_inverse_mass_list = [0.0] * 9
        self._sole_velocity = np.zeros(3)
        self._sole_terms_fresh = False
        self._normal_force_n = 0.0
        self._friction_limit_n = 0.0
        self._pushes: dict[int, _Push] = {}
        self._push_site_views: dict[int, tuple] = {}
        self._push_torques_stale = False
        self._xfrc_dirty = True  # xfrc_applied may hold pushes (forces other than the sole friction's)
        self._xfrc = d.xfrc_applied
        self._xfrc_plane = d.xfrc_applied[self.plane_body]
        self._plane_com = d.xipos[self.plane_body]
        self._board_normal = np.zeros(3)
        self._board_normal_list = self._board_normal.tolist()

    def board_placed(self) -> None:
        """Read the board's top-face normal (it is static: once, after the first kinematics)."""
        if self._has_board:
            self._board_normal = self._data.geom_xmat[self._board].reshape(3, 3)[:, 2].copy()
            self._board_normal_list = self._board_normal.tolist()

    def reset(self) -> None:
        """No pushes, no friction; every cached term stale."""
        self._pushes.clear()
        self._tau_push[:] = 0.0
        self._push_torques_stale = False
        self._tau_friction[:] = 0.0
        self._friction_applied = False
        self._xfrc_dirty = True
        self._sole_terms_fresh = False

    # ------------------------------------------------------------------ pushes
    @property
    def pushing(self) -> bool:
        return bool(self._pushes)

    def apply(self, site_id: int, force_n, torque_nm) -> None:
        """Push at ``site_id`` with a world-frame force (3, N) and torque (3, Nm); replaces that site's push."""
        force = np.array(force_n, dtype=float)
        torque = np.array(torque_nm, dtype=float)
        if force.shape != (3,) or torque.shape != (3,):
            raise ArmPhysicsError(
                f"force_n and torque_nm must have 3 values each, got {force.shape} and {torque.shape}"
            )
        force_list, torque_list = force.tolist(), torque.tolist()
        if not all(map(math.isfinite, force_list + torque_list)):
            raise ArmPhysicsError("external wrench must be finite")
        self._pushes[site_id] = _Push(force, torque, force_list, torque_list, *self._push_views(site_id))
        self._push_torques_stale = True

    def clear(self, site_id: int | None = None) -> None:
        """Release the push at ``site_id``, or every push when it is None."""
        if site_id is None:
            self._pushes.clear()
        else:
            self._pushes.pop(site_id, None)
        self._push_torques_stale = True

    def _push_views(self, site_id: int) -> tuple:
        """(site position, body id, body CoM, body's xfrc_applied row) views for pushes at ``site_id``."""
        views = self._push_site_views.get(site_id)
        if views is None:
            d, body = self._data, int(self._model.site_bodyid[site_id])
            views = self._push_site_views[site_id] = (d.site_xpos[site_id], body, d.xipos[body], d.xfrc_applied[body])
        return views

    def before_step(self, refresh: bool) -> None:
        """This step's body forces: the pushes, then the sole friction (``refresh``: a slow-terms step)."""
        self._apply_pushes()
        self._apply_sole_friction(refresh)

    def _apply_pushes(self) -> None:
        """Start this step's body forces: clear the last step's, then add the pushes.

        Without pushes only the sole friction's row can be set, and
        _apply_sole_friction overwrites or clears it, so nothing is cleared here.
        """
        if self._xfrc_dirty or (self._pushes and self._friction_applied):
            self._xfrc.fill(0.0)
            self._xfrc_dirty = False
            self._friction_applied = False
        if not self._pushes:
            return
        self._xfrc_dirty = True
        self._update_push_torques()
        for push in self._pushes.values():
            fx, fy, fz = push.force_list
            tx, ty, tz = push.torque_list
            px, py, pz = push.site_xpos.tolist()
            cx, cy, cz = push.body_com.tolist()
            rx, ry, rz = px - cx, py - cy, pz - cz  # xfrc_applied acts at the body's CoM
            wrench = (fx, fy, fz, tx + (ry * fz - rz * fy), ty + (rz * fx - rx * fz), tz + (rx * fy - ry * fx))
            np.add(push.body_xfrc, wrench, out=push.body_xfrc)

    def _update_push_torques(self) -> None:
        """Joint torques J^T [f; t] of the pushes at the current state."""
        self._tau_push.fill(0.0)
        m, d = self._model, self._data
        for push in self._pushes.values():
            mujoco.mj_applyFT(m, d, push.force, push.torque, push.site_xpos, push.body, self._tau_push)
        self._push_torques_stale = False

    # ------------------------------------------------------------------ contacts
    def collect_contacts(self) -> None:
        """Joint torques of all contacts and the plane-on-board normal force, from the solved step."""
        d = self._data
        self._normal_force_n = 0.0
        self._friction_limit_n = 0.0
        if d.ncon == 0:
            self._tau_contact.fill(0.0)
            return
        contact = d.contact
        addresses = contact.efc_address.tolist()  # first constraint row of each contact, -1: excluded
        rows = [address for address in addresses if address >= 0]
        if not rows:
            self._tau_contact.fill(0.0)
            return
        # Constraint rows come as equality, friction, limit, then contact rows in contact order.
        first = min(rows)
        efc_force = d.efc_force
        nefc = len(efc_force)
        jac = d.efc_J[first * JOINT_COUNT : nefc * JOINT_COUNT].reshape(nefc - first, JOINT_COUNT)
        np.matmul(efc_force[first:], jac, out=self._tau_contact)
        if not self._has_board:
            return
        # A Python loop over the few contacts costs less than numpy's masks here.
        keys = (contact.geom @ self._geom_pair_key).tolist()
        board_pairs = self._plane_board_keys
        selected = [i for i, key in enumerate(keys) if key in board_pairs and addresses[i] >= 0]
        if not selected:
            return
        forces = efc_force.tolist()
        friction = contact.friction[:, 0].tolist()
        normal_sum = friction_limit = 0.0
        for i in selected:
            # Elliptic cones: the first constraint row of a contact is its normal force.
            normal = forces[addresses[i]]
            normal_sum += normal
            # MuJoCo mixes each pair's friction coefficient even for condim 1 contacts.
            friction_limit += normal * friction[i]
        self._normal_force_n = normal_sum
        self._friction_limit_n = friction_limit

    def _apply_sole_friction(self, refresh: bool) -> None:
        """Coulomb friction of the board on the sliding sole, at the tcp (on the sole, under the iron).

        MuJoCo's own soft friction makes a sliding sole hop (the normal force
        chatters between 0 and twice its mean, whatever the solver settings),
        so sole and board have condim 1 in the MJCF and the friction is added here.

        f = -(sum mu_i N_i) v_t / sqrt(|v_t|^2 + v_eps^2), N_i from the last step; the
        regularisation v_eps makes it a stiff damper near rest (MuJoCo's own
        friction creeps as well: no true stiction), its slope capped for
        stability by the sole's apparent mass.
        """
        friction_limit = self._friction_limit_n  # sum of mu_i N_i over the sole's contacts
        if friction_limit <= 0.0:
            if self._friction_applied:  # last step's friction is still in the plane's row
                self._tau_friction.fill(0.0)
                self._xfrc_plane.fill(0.0)
                self._friction_applied = False
            self._sole_terms_fresh = False
            return
        self._fresh_jacobians()
        jacp = self._jacp
        vx, vy, vz = np.matmul(jacp, self._qvel, out=self._sole_velocity).tolist()
        nx, ny, nz = self._board_normal_list
        along_normal = vx * nx + vy * ny + vz * nz
        vx, vy, vz = vx - along_normal * nx, vy - along_normal * ny, vz - along_normal * nz
        speed_sq = vx * vx + vy * vy + vz * vz
        slope = friction_limit / math.sqrt(speed_sq + SOLE_FRICTION_V_EPS_M_S**2)
        # Near rest the friction is an explicit damper; keep it below half the
        # rate that would reverse the sole's velocity within one step.
        # 1 / apparent mass of the sole along its sliding direction: u^T (J M^-1 J^T) u;
        # near rest the tangential trace, which bounds it for every direction.
        if refresh or not self._sole_terms_fresh:
            mujoco.mj_solveM(self._model, self._data, self._minv_jp_sole, jacp)
            np.matmul(self._minv_jp_sole, jacp.T, out=self._sole_inverse_mass)
            self._sole_inverse_mass_list = self._sole_inverse_mass.reshape(9).tolist()
            self._sole_terms_fresh = True
        a00, a01, a02, a10, a11, a12, a20, a21, a22 = self._sole_inverse_mass_list
        sliding = speed_sq > 1e-12
        ux, uy, uz = (vx, vy, vz) if sliding else (nx, ny, nz)
        quadratic = (
            ux * (a00 * ux + a01 * uy + a02 * uz)
            + uy * (a10 * ux + a11 * uy + a12 * uz)
            + uz * (a20 * ux + a21 * uy + a22 * uz)
        )
        inverse_mass_along = quadratic / speed_sq if sliding else a00 + a11 + a22 - quadratic
        slope = min(slope, 0.5 / (inverse_mass_along * self._dt))
        fx, fy, fz = -slope * vx, -slope * vy, -slope * vz
        px, py, pz = self._tcp_xpos.tolist()
        cx, cy, cz = self._plane_com.tolist()
        rx, ry, rz = px - cx, py - cy, pz - cz  # xfrc_applied acts at the body's CoM
        row = (fx, fy, fz, ry * fz - rz * fy, rz * fx - rx * fz, rx * fy - ry * fx)
        if self._xfrc_dirty:  # pushes share the rows: add to them
            self._xfrc_plane += row
        else:
            self._xfrc_plane[:] = row
        self._friction_applied = True
        np.matmul((fx, fy, fz), jacp, out=self._tau_friction)  # J_tcp^T f: the tcp rides on the plane

    def normal_force_n(self) -> float:
        """Normal force of the plane on the board in the last step (N, >= 0; 0 without a board)."""
        return max(self._normal_force_n, 0.0)

    def external_joint_torques(self, out: np.ndarray) -> None:
        """J^T of every external force (contacts, friction, pushes) into ``out`` (7, Nm)."""
        if self._pushes:
            if self._push_torques_stale:  # pushed since the last step
                self._update_push_torques()
            np.add(self._tau_contact, self._tau_push, out=out)
            out += self._tau_friction
        else:
            np.add(self._tau_contact, self._tau_friction, out=out)
