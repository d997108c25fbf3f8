"""The panel's longer jobs, each built in its own module and reached through the appliance
(appliance/service.py Appliance): the emulator's hand and scripted demonstrator
(appliance/emulation.py), the board and the balance at a real robot
(appliance/trials/board_registration.py, weighing.py), improvement sessions
(appliance/improvement.py), transfer trials (appliance/trials/trial_service.py) and
previews (appliance/previews.py)."""
from __future__ import annotations

import dataclasses

import numpy as np

from appliance.api import BoardPreset, EpisodeInfo, MotionPreview, Progress
from appliance.emulation import Emulation
from appliance.errors import UserError


class PanelJobs:
    """Part of :class:`appliance.service.Appliance`."""

    # --- emulator-only conveniences (appliance/emulation.py) ---------------------
    def _emulation(self, what: str) -> Emulation:
        if self.emulation is None:
            raise UserError(f"{what} is emulator-only: this appliance runs a real robot")
        return self.emulation

    def emulator_control(self):
        """The emulator's control channel client (pushes, truth, faults)."""
        return self._emulation("the emulator's control channel").control()

    def push_hand(self, force_n) -> None:
        """The panel's draggable hand: push the plate's handle (emulator, teach mode)."""
        self._emulation("the draggable hand").push_hand(self, force_n)

    def run_scripted_demonstrator(
        self, board: str, progress: Progress | None = None, *, seed: int = 0, name: str = "", task: str = "planing"
    ) -> EpisodeInfo:
        """Emulator only: the virtual demonstrator guides the arm in teach mode
        through one planing stroke on ``board`` while it is recorded (as ``task``)."""
        self._tare_at_rest()
        return self._emulation("the scripted demonstrator").run_scripted_demonstrator(
            self, board, progress, seed=seed, name=name, task=task)

    def _tare_at_rest(self) -> None:
        """Tare while the arm holds the tool at rest, as `appliance record` and `improve` do before
        they begin: offsets drift, and without a tool-load calibration the tool's weight is part of
        the bias (a stroke recorded untared reads the plane's weight, about -19 N, as its normal
        force). Skipped when the arm is not holding (e.g. already in teach, hands on the tool)."""
        if self.client.status().ft_connected and self.link_status().mode == "hold":
            self.tare()

    # --- the board and the balance (real robot) ----------------------------------
    @property
    def needs_board_registration(self) -> bool:
        """A real robot finds the board by touching it; the emulator knows where it is."""
        return self.emulation is None

    def register_board(self, board: str, progress: Progress | None = None, *, extent: str = "probe",
                       edge_search_m: float | None = None):
        """Find the clamped board under the parked plane by guarded contacts
        (appliance/trials/board_registration.py): its plane, and its extent by probing the
        edges (each within ``edge_search_m`` of where the board's nominal size puts it), from
        the two corners taught in teach mode (``teach_board_corner``), or the nominal size.
        Returns its BoardFrame and keeps it."""
        from appliance.trials.board_registration import (RegistrationRefused, RegistrationSettings, SoleFootprint,
                                                         register_board)
        from appliance.trials.boards import board_spec

        spec = board_spec(board)
        tool = self.config.tool
        settings = RegistrationSettings(sole=SoleFootprint(tool.sole_ahead_m, tool.sole_behind_m,
                                                           tool.sole_half_width_m))
        if edge_search_m is not None:
            if not 0.005 <= edge_search_m <= 0.2:
                raise RegistrationRefused(f"the edge search must be 5..200 mm, got {1000 * edge_search_m:g} mm")
            settings = dataclasses.replace(settings, edge_search_m=float(edge_search_m))
        corners = None
        if extent == "corners":
            if len(self.taught_corners) < 2:
                raise RegistrationRefused(f"teach two opposite corners of the board first (taught: "
                                          f"{len(self.taught_corners)}): in teach mode guide the plane's tcp mark "
                                          "over a corner and confirm it, then the opposite corner")
            corners = np.array(self.taught_corners[-2:])
        say = (lambda message: progress(0.5, message)) if progress else (lambda message: None)
        self.board_frame = register_board(self, spec.length_m, spec.width_m, settings, say=say, extent=extent,
                                          corners_m=corners)
        self.taught_corners = []
        return self.board_frame

    def teach_board_corner(self) -> np.ndarray:
        """Teach mode: keep where the operator holds the plane (its TCP) as a corner of the board;
        the last two taught are the ones ``register_board(extent="corners")`` uses."""
        from appliance.trials.board_registration import taught_corner

        corner = taught_corner(self)
        self.taught_corners = (self.taught_corners + [corner])[-2:]
        return corner

    def chip_scale(self):
        """The lab balance of [scale] (appliance/trials/weighing.py ChipScale), opened on first
        use and kept until ``stop``; None when no balance is configured."""
        if not self.config.scale.port:
            return None
        if self._chip_scale is None:
            from appliance.trials.weighing import ChipScale

            self._chip_scale = ChipScale.open(self.config.scale)
        return self._chip_scale

    # --- improvement sessions (the panel's Improve tab) ------------------------
    def start_improvement(self, demo_id: int, board: str):
        from appliance import improvement

        self._tare_at_rest()
        return improvement.start(self, demo_id, board)

    def resume_improvement(self, session_id: int):
        from appliance import improvement

        self._tare_at_rest()
        return improvement.resume(self, session_id)

    def improvement_sessions(self) -> list:
        from appliance import improvement

        return improvement.summaries(self)

    # --- transfer trials (the panel's Trials tab) ---------------------------------
    @property
    def trials(self):
        """The TrialService that runs ball-in-a-cup / basketball trials in the background."""
        from appliance.trials.trial_service import TrialService

        if getattr(self, "_trials", None) is None:
            self._trials = TrialService(self.data_dir, app=self)
        return self._trials

    # --- previews and boards ----------------------------------------------------
    def preview_action(self, action: str, **params) -> MotionPreview:
        """What a panel action will do before it is confirmed (appliance/previews.py)."""
        from appliance import previews

        self._require_running()
        return previews.preview_action(self, action, **params)

    def board_presets(self) -> list[BoardPreset]:
        from sim.planing import BOARD_PRESETS

        return [BoardPreset(b.name, f"{b.species.name}, {100 * b.length_m:.0f} x {100 * b.width_m:.0f} cm, "
                                    f"{b.moisture_pct:g} % moisture, blade {b.blade_projection_mm:g} mm")
                for b in BOARD_PRESETS.values()]
