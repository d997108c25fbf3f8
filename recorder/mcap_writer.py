"""One episode's MCAP file: ROS 2 CDR channels and metadata records.

ros2 profile, ``ros2msg`` schemas and CDR messages only (what
``mcap_ros2.writer`` would write, byte for byte; the per-cycle streams
batch-wise), written through :class:`recorder.mcap_file.BlockMcapWriter`.
The F/T wrench is compensated with calibration's tool-load model
(:class:`calibration.gravity_compensation.GravityCompensator`) and filtered
with its steady-state Kalman filter; each link statistics message carries a
fit of the controller clock against the host clock
(:func:`calibration.clock_alignment.estimate_clock_offset`).
Unlike ``mcap_ros2``'s writer this keeps the file object, so
:meth:`EpisodeWriter.sync` can close the open chunk and fsync: after it
returns, everything written so far survives a kill -9.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
from mcap.well_known import MessageEncoding, Profile, SchemaEncoding

from calibration.clock_alignment import estimate_clock_offset
from calibration.errors import ClockAlignmentError
from calibration.filters import SteadyStateWrenchKalman
from calibration.frames import WristFrames
from calibration.gravity_compensation import GravityCompensator
from calibration.tool_load import bias_only_load
from drivers.fri.codec import frames_to_rotations_positions, wrench_from_tcp_ft
from drivers.types import CYCLE_SAMPLE_DTYPE, LinkMode, SafetyFlag
from recorder import channels as ch
from recorder.mcap_file import BlockMcapWriter
from recorder.ros2_types import CdrWriter, split_stamp

LIBRARY = "skill-appliance recorder"
STATISTICS_CYCLES = 1000  # a /link/statistics message per this many cycles (1 s at 1 kHz), and one at close
DIAGNOSTIC_OK, DIAGNOSTIC_WARN, DIAGNOSTIC_ERROR = 0, 1, 2
_FRI_QUALITY_OK = 2
_ERROR_FLAGS = SafetyFlag.LINK_LOST | SafetyFlag.FORCE_LIMIT_STOP


def no_compensation() -> GravityCompensator:
    """Compensation with nothing known: zero bias, no tool, sensor axes = the measured frame's."""
    return GravityCompensator(bias_only_load(np.zeros(6)), WristFrames(T_flange_sensor=np.eye(4), T_sensor_tool=np.eye(4)))


def _value_text(value) -> str:
    return value if isinstance(value, str) else json.dumps(value, sort_keys=True, default=str)


class RecordingError(RuntimeError):
    """A recording that cannot be written (bad records, closed file, bad metadata)."""


def _as_metadata(values: dict) -> dict[str, str]:
    """MCAP metadata is str -> str: strings stay, everything else becomes JSON."""
    out = {}
    for key, value in values.items():
        if not isinstance(key, str):
            raise RecordingError(f"metadata keys must be strings, got {key!r}")
        out[key] = value if isinstance(value, str) else json.dumps(value, sort_keys=True)
    return out


class EpisodeWriter:
    """Writes cycle records, events and metadata of one episode to ``path``.

    ``clock_offset_s`` maps the link's monotonic ``t_host_s`` to Unix time
    (``unix = t_host_s + clock_offset_s``) for MCAP log times and ROS stamps.
    ``compensator``: the tool-load compensation (default: none known);
    ``cycle_s``: the controller's cycle, the Kalman filter's time step.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        metadata: dict,
        *,
        clock_offset_s: float,
        compensator: GravityCompensator | None = None,
        cycle_s: float = 0.001,
        compression: str = "zstd",
    ):
        self.path = Path(path)
        if self.path.exists():
            raise RecordingError(f"episode file {self.path} already exists")
        self.clock_offset_s = float(clock_offset_s)
        self._clock_offset_ns = int(round(self.clock_offset_s * 1e9))
        self.compensator = compensator if compensator is not None else no_compensation()
        self.cycle_s = float(cycle_s)
        self.ft_filter = SteadyStateWrenchKalman(dt_s=self.cycle_s)
        self._file = open(self.path, "wb")
        self._writer = BlockMcapWriter(self._file, profile=Profile.ROS2, library=LIBRARY, compression=compression)
        self._closed = False
        self._channel_ids = self._register_channels()
        self._writer.add_metadata("episode", _as_metadata(metadata))
        self._writer.add_metadata(
            "recording",
            _as_metadata(
                {
                    "clock_offset_s": repr(self.clock_offset_s),
                    "time_base": "log_time = (t_host_s + clock_offset_s) * 1e9; sequence = cycle mod 2**32",
                    "controller_clock": "controller_time_s = unwrapped krc_seq steps since the first cycle x cycle_s",
                    "cycle_s": repr(self.cycle_s),
                    "compensation": self.compensator.describe(),
                    "ft_filter": {
                        "kind": "steady-state Kalman, constant-rate model (calibration.filters)",
                        "bandwidth_hz": self.ft_filter.model.bandwidth_hz,
                        "measurement_std": self.ft_filter.model.measurement_std.tolist(),
                        "dt_s": self.cycle_s,
                    },
                    "joint_names": list(ch.JOINT_NAMES),
                }
            ),
        )
        self.messages_written = 0
        self.cycles_written = 0
        self.first_cycle: int | None = None
        self.last_cycle: int | None = None
        self.missing_cycles = 0
        self.ring_lost = 0
        self._last_mode: int | None = None
        self._last_krc_seq: int | None = None
        self._controller_ticks = 0  # controller cycles from the first record to the last one written
        self._pending_link: list[np.ndarray] = []
        self._pending_controller_s: list[np.ndarray] = []
        self._pending_missing = 0
        self._pending_lost = 0
        self._clock_pairs: list[tuple[float, float]] = []  # (controller s, host s) of each window's least-delayed cycle
        self.sync()

    def _register_channels(self) -> dict[str, int]:
        schema_ids = {
            ros_type: self._writer.register_schema(ros_type, SchemaEncoding.ROS2, msgdef.encode())
            for ros_type, msgdef in ch.MSGDEFS.items()
        }
        return {
            c.topic: self._writer.register_channel(
                c.topic, MessageEncoding.CDR, schema_ids[c.ros_type], {"offered_qos_profiles": ch.OFFERED_QOS_PROFILES}
            )
            for c in (*ch.CDR_CHANNELS, *ch.MESSAGE_CHANNELS)
        }

    def _check_open(self) -> None:
        if self._closed:
            raise RecordingError(f"episode file {self.path} is already closed")

    def log_time_ns(self, t_host_s: np.ndarray) -> np.ndarray:
        """Host monotonic seconds to Unix nanoseconds (integer offset: float64 cannot hold 1e18 ns to 1 ns)."""
        return np.rint(np.asarray(t_host_s, dtype=np.float64) * 1e9).astype(np.int64) + self._clock_offset_ns

    def _emit(self, channel: ch.CdrChannel, raw: np.ndarray, log_ns: np.ndarray, seq: np.ndarray) -> None:
        self._writer.add_message_block(self._channel_ids[channel.topic], log_ns, seq, raw)
        self.messages_written += len(seq)

    def _batch(self, channel: ch.CdrChannel, stamp_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raw, fields = channel.layout.new_batch(len(stamp_ns))
        fields["sec"], fields["nanosec"] = split_stamp(stamp_ns)
        return raw, fields

    def write_cycles(self, records: np.ndarray, ring_lost: int = 0) -> int:
        """Convert and write a batch of CYCLE_SAMPLE_DTYPE records; returns messages written."""
        self._check_open()
        if records.dtype != CYCLE_SAMPLE_DTYPE:
            raise RecordingError(f"write_cycles expects CYCLE_SAMPLE_DTYPE records, got dtype {records.dtype}")
        self.ring_lost += ring_lost
        n = len(records)
        if n == 0:
            return 0
        before = self.messages_written
        cycles = records["cycle"]
        log_ns = self.log_time_ns(records["t_host_s"])
        seq = (cycles & np.uint64(0xFFFFFFFF)).astype(np.int64)
        missing = self._count_missing(cycles)
        steps = self._controller_steps(records["krc_seq"])
        controller_s = (self._controller_ticks + np.cumsum(steps)) * self.cycle_s
        self._controller_ticks += int(steps.sum())

        self._write_link_cycles(records, controller_s, log_ns, seq)
        self._write_joints(records, log_ns, seq)
        self._write_poses(records, log_ns, seq)
        self._write_robot_wrenches(records, log_ns, seq)
        self._write_ft(records, steps, log_ns, seq)
        self._pending_link.append(records)
        self._pending_controller_s.append(controller_s)
        self._pending_missing += missing
        self._pending_lost += ring_lost
        if sum(len(b) for b in self._pending_link) >= STATISTICS_CYCLES:
            self._write_statistics()
        self._write_mode_changes(records)

        if self.first_cycle is None:
            self.first_cycle = int(cycles[0])
        self.last_cycle = int(cycles[-1])
        self.cycles_written += n
        return self.messages_written - before

    def _count_missing(self, cycles: np.ndarray) -> int:
        c = cycles.astype(np.int64)
        steps = np.diff(c)
        missing = int(np.sum(steps[steps > 1] - 1))
        if self.last_cycle is not None and c[0] > self.last_cycle + 1:
            missing += int(c[0] - self.last_cycle - 1)
        self.missing_cycles += missing
        return missing

    def _controller_steps(self, krc_seq: np.ndarray) -> np.ndarray:
        """Controller cycles since the previous record (sendSeqCount is u16: steps modulo 2**16;
        the first record of the episode is step 0). A lost measurement makes a step of 2 or more."""
        seq = krc_seq.astype(np.int64)
        previous = np.concatenate(([seq[0] if self._last_krc_seq is None else self._last_krc_seq], seq[:-1]))
        self._last_krc_seq = int(seq[-1])
        return (seq - previous) % 0x10000

    def _write_link_cycles(self, r: np.ndarray, controller_s: np.ndarray, log_ns: np.ndarray, seq: np.ndarray) -> None:
        raw, f = self._batch(ch.LINK_CYCLES, log_ns)
        for name in f.dtype.names:
            if name == "controller_time_s":
                f[name] = controller_s
            elif name not in ("sec", "nanosec"):
                f[name] = r[name]
        self._emit(ch.LINK_CYCLES, raw, log_ns, seq)

    def _write_joints(self, r: np.ndarray, log_ns: np.ndarray, seq: np.ndarray) -> None:
        raw, f = self._batch(ch.JOINT_STATES, log_ns)
        f["position"] = r["msr_jnt_pos"]
        f["effort"] = r["msr_jnt_trq"]
        self._emit(ch.JOINT_STATES, raw, log_ns, seq)
        raw, f = self._batch(ch.JOINT_COMMANDED, log_ns)
        f["position"] = r["cmd_jnt_pos"]
        self._emit(ch.JOINT_COMMANDED, raw, log_ns, seq)
        raw, f = self._batch(ch.JOINT_EXTERNAL_TORQUE, log_ns)
        f["effort"] = r["est_ext_jnt_trq"]
        self._emit(ch.JOINT_EXTERNAL_TORQUE, raw, log_ns, seq)

    def _write_poses(self, r: np.ndarray, log_ns: np.ndarray, seq: np.ndarray) -> None:
        poses = (
            (ch.TCP_POSE_MEASURED, "msr_cart_pos"),
            (ch.TCP_POSE_COMMANDED, "cmd_cart_pos"),
            (ch.TCP_POSE_SETPOINT, "setpoint_cart_pos"),
        )
        n = len(r)
        R, p = frames_to_rotations_positions(np.concatenate([r[column] for _, column in poses]))
        q = quaternions_xyzw(R)
        for k, (channel, _) in enumerate(poses):
            raw, f = self._batch(channel, log_ns)
            f["position"] = p[k * n : (k + 1) * n]
            f["orientation"] = q[k * n : (k + 1) * n]
            self._emit(channel, raw, log_ns, seq)

    def _write_robot_wrenches(self, r: np.ndarray, log_ns: np.ndarray, seq: np.ndarray) -> None:
        for channel, column in ((ch.WRENCH_KRC_ESTIMATE, "est_ext_tcp_ft"), (ch.WRENCH_SETPOINT, "setpoint_tcp_ft")):
            w = wrench_from_tcp_ft(r[column])
            raw, f = self._batch(channel, log_ns)
            f["force"] = w[:, :3]
            f["torque"] = w[:, 3:]
            self._emit(channel, raw, log_ns, seq)

    def _write_ft(self, r: np.ndarray, steps: np.ndarray, log_ns: np.ndarray, seq: np.ndarray) -> None:
        valid = r["ft_valid"] != 0
        if not valid.any():
            # The filter still predicts through cycles without a sample.
            self.ft_filter.filter_cycles(np.zeros((len(r), 6)), valid, steps)
            return
        R_base_flange, _ = frames_to_rotations_positions(r["msr_cart_pos"])
        comp_sensor = np.zeros((len(r), 6))
        comp_sensor[valid], comp_base = self.compensator.contact_wrench_batch(r["ft_wrench"][valid], R_base_flange[valid])
        filtered = self.ft_filter.filter_cycles(comp_sensor, valid, steps)[valid]
        filtered_base = self.compensator.base_axes(filtered, R_base_flange[valid])
        log_v, seq_v = log_ns[valid], seq[valid]
        stamp = self.log_time_ns(r["ft_t_host_s"][valid])
        for channel, wrench in (
            (ch.FT_RAW, r["ft_wrench"][valid]),
            (ch.FT_COMPENSATED_SENSOR, comp_sensor[valid]),
            (ch.FT_COMPENSATED_BASE, comp_base),
            (ch.FT_FILTERED, filtered),
            (ch.FT_FILTERED_BASE, filtered_base),
        ):
            raw, f = self._batch(channel, stamp)
            f["force"] = wrench[:, :3]
            f["torque"] = wrench[:, 3:]
            self._emit(channel, raw, log_v, seq_v)

    def _write_message(self, channel: ch.MessageChannel, log_ns: int, data: bytes) -> None:
        self._writer.add_message(self._channel_ids[channel.topic], log_ns, data)
        self.messages_written += 1

    def _clock_fit(self, controller_s: np.ndarray, host_s: np.ndarray) -> dict:
        """Controller clock against host receive times over one window (s, ppm); empty when not estimable."""
        keep = np.concatenate(([True], np.diff(controller_s) > 0))  # a repeated sendSeqCount adds no pair
        try:
            fit = estimate_clock_offset(controller_s[keep], host_s[keep])
        except ClockAlignmentError:
            return {}
        least = int(np.argmin(host_s - controller_s))
        self._clock_pairs.append((float(controller_s[least]), float(host_s[least])))
        return {"clock_offset_s": fit.offset_s, "clock_drift_ppm": fit.drift_ppm, "clock_jitter_s": fit.jitter_s}

    def _write_statistics(self) -> None:
        """A diagnostic_msgs/DiagnosticArray over the cycles gathered since the last one."""
        if not self._pending_link:
            return
        r = np.concatenate(self._pending_link)
        controller_s = np.concatenate(self._pending_controller_s)
        missing, ring_lost = self._pending_missing, self._pending_lost
        self._pending_link, self._pending_controller_s, self._pending_missing, self._pending_lost = [], [], 0, 0
        latency = r["answer_latency_s"]
        flags = int(np.bitwise_or.reduce(r["safety_flags"]))
        quality_min = int(r["quality"].min())
        values = {
            "first_cycle": int(r["cycle"][0]),
            "last_cycle": int(r["cycle"][-1]),
            "cycles": len(r),
            "missing_cycles": missing,
            "ring_lost": int(ring_lost),
            "answer_latency_mean_s": float(latency.mean()),
            "answer_latency_max_s": float(latency.max()),
            "quality_min": quality_min,
            "mode": int(r["mode"][-1]),
            "safety_flags_any": flags,
            "ft_samples": int(np.count_nonzero(r["ft_valid"])),
            "ft_saturated": int(np.count_nonzero(r["ft_saturated"])),
            **self._clock_fit(controller_s, r["t_host_s"]),
        }
        problems = []
        if missing or ring_lost:
            problems.append(f"{missing} cycles missing, {ring_lost} lost to ring overrun")
        if quality_min < _FRI_QUALITY_OK:
            problems.append(f"FRI quality fell to {quality_min}")
        if flags & _ERROR_FLAGS:
            problems.append(f"safety flags 0x{flags:x}")
        level = DIAGNOSTIC_ERROR if flags & _ERROR_FLAGS else DIAGNOSTIC_WARN if problems else DIAGNOSTIC_OK
        t0 = int(self.log_time_ns(r["t_host_s"][:1])[0])
        data = (
            CdrWriter()
            .header(t0, "")
            .uint32(1)  # one DiagnosticStatus
            .uint8(level)
            .string("appliance/link")
            .string("; ".join(problems) or f"{len(r)} cycles ok")
            .string("fri")
            .key_values([(key, _value_text(value)) for key, value in values.items()])
            .bytes()
        )
        self._write_message(ch.LINK_STATISTICS, t0, data)

    def _write_mode_changes(self, r: np.ndarray) -> None:
        modes = r["mode"].astype(np.int64)
        previous = np.concatenate(([self._last_mode if self._last_mode is not None else -1], modes[:-1]))
        for i in np.flatnonzero(modes != previous):
            old = int(previous[i])
            self.write_event(
                "mode_change",
                float(r["t_host_s"][i]),
                {
                    "cycle": int(r["cycle"][i]),
                    "from": None if old < 0 else old,
                    "to": int(modes[i]),
                    "to_name": LinkMode(int(modes[i])).name.lower() if int(modes[i]) in LinkMode._value2member_map_ else "",
                },
            )
        self._last_mode = int(modes[-1])

    def write_event(self, kind: str, t_host_s: float, data: dict) -> None:
        """An event at host monotonic time ``t_host_s`` (mode change, operator entry, annotation...)."""
        self._check_open()
        if not kind:
            raise RecordingError("an event needs a kind")
        if not isinstance(data, dict) or not all(isinstance(key, str) for key in data):
            raise RecordingError(f"event data must be a dict with string keys, got {data!r}")
        t = int(self.log_time_ns(np.array([t_host_s]))[0])
        message = (
            CdrWriter()
            .header(t, "")
            .string(kind)
            .float64(float(t_host_s))
            .key_values([(key, _value_text(value)) for key, value in data.items()])
            .bytes()
        )
        self._write_message(ch.EVENTS, t, message)

    def add_metadata(self, name: str, values: dict) -> None:
        self._check_open()
        self._writer.add_metadata(name, _as_metadata(values))

    def sync(self) -> None:
        """Close the open chunk, write it out and fsync: what is written now survives a crash."""
        self._check_open()
        self._writer.flush()
        os.fsync(self._file.fileno())

    def summary(self) -> dict:
        return {
            "cycles": self.cycles_written,
            "controller_cycles": self._controller_ticks + (1 if self.cycles_written else 0),
            "messages": self.messages_written,
            "first_cycle": self.first_cycle,
            "last_cycle": self.last_cycle,
            "missing_cycles": self.missing_cycles,
            "ring_lost": self.ring_lost,
            **self.clock_fit(),
        }

    def clock_fit(self) -> dict:
        """The episode's controller clock against the host clock, fitted to each statistics window's
        least-delayed cycle (``host_s = controller_s + offset_s + drift``); empty with fewer than 3 windows."""
        if len(self._clock_pairs) < 3:
            return {}
        controller_s, host_s = np.array(self._clock_pairs).T
        try:
            fit = estimate_clock_offset(controller_s, host_s)
        except ClockAlignmentError:
            return {}
        return {"clock_offset_s": fit.offset_s, "clock_drift_ppm": fit.drift_ppm, "clock_jitter_s": fit.jitter_s}

    def close(self, end_metadata: dict | None = None) -> Path:
        """Write the end-of-episode metadata, the summary and the footer; fsync; return the path."""
        if self._closed:
            return self.path
        self._write_statistics()
        self._writer.add_metadata("episode_end", _as_metadata({**self.summary(), **(end_metadata or {})}))
        self._writer.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        self._closed = True
        return self.path


def quaternions_xyzw(rotations: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) to unit quaternions (N, 4) in ROS order x, y, z, w, with w >= 0.

    Shepperd's method, all four cases evaluated per row and the safe one picked; the result is
    normalised (the frames come as float32). Not scipy's Rotation.from_matrix: on the recorder's
    small batches that is 2.2x slower (328 against 147 us per 20 frames, scipy 1.17.1), which took
    the recorder thread from under 10 % to 14 % of a core at 1 kHz (tests/recorder/test_recording.py).
    """
    R = np.asarray(rotations, dtype=np.float64)
    r00, r11, r22 = R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]
    d21, d02, d10 = R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]
    s01, s02, s12 = R[:, 0, 1] + R[:, 1, 0], R[:, 0, 2] + R[:, 2, 0], R[:, 1, 2] + R[:, 2, 1]
    diag = np.stack((r00 + r11 + r22, r00 - r11 - r22, -r00 + r11 - r22, -r00 - r11 + r22))  # (4, N)
    pick = np.argmax(diag, axis=0)
    s = 2.0 * np.sqrt(np.maximum(1.0 + diag[pick, np.arange(len(pick))], 1e-300))
    quarter_s2 = 0.25 * s * s
    num = np.stack((
        np.stack((d21, d02, d10, quarter_s2)),
        np.stack((quarter_s2, s01, s02, d21)),
        np.stack((s01, quarter_s2, s12, d02)),
        np.stack((s02, s12, quarter_s2, d10)),
    ))  # (case, component, N)
    q = num[pick, :, np.arange(len(pick))] / s[:, None]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 3] < 0] *= -1.0
    return q
