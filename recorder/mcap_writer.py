"""One episode's MCAP file: ROS 2 CDR channels, JSON channels and metadata records.

ros2 profile, ``ros2msg`` schemas and the recorder's own fixed-layout CDR
encoding (what ``mcap_ros2.writer`` would write, byte for byte, but
batch-wise), written through :class:`recorder.mcap_file.BlockMcapWriter`.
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

from drivers.types import CYCLE_SAMPLE_DTYPE
from recorder import channels as ch
from recorder.conversion import (
    ToolLoadCompensator,
    WrenchCompensator,
    fri_frames_to_rotation_translation,
    rotation_to_quaternion_xyzw,
    wrench_from_fri_order,
)
from recorder.mcap_file import BlockMcapWriter
from recorder.ros2_types import split_stamp

LIBRARY = "skill-appliance recorder"
LINK_JSON_CYCLES = 100  # /link/cycles and /link/statistics carry up to this many cycles (and are written at every sync)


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
    """

    def __init__(
        self,
        path: str | os.PathLike,
        metadata: dict,
        *,
        clock_offset_s: float,
        compensator: WrenchCompensator | None = None,
        compression: str = "zstd",
    ):
        self.path = Path(path)
        if self.path.exists():
            raise RecordingError(f"episode file {self.path} already exists")
        self.clock_offset_s = float(clock_offset_s)
        self._clock_offset_ns = int(round(self.clock_offset_s * 1e9))
        self.compensator = compensator if compensator is not None else ToolLoadCompensator()
        self._file = open(self.path, "wb")
        self._writer = BlockMcapWriter(self._file, profile=Profile.ROS2, library=LIBRARY, compression=compression)
        self._closed = False
        self._cdr_ids = self._register_cdr_channels()
        self._json_ids = self._register_json_channels()
        self._writer.add_metadata("episode", _as_metadata(metadata))
        self._writer.add_metadata(
            "recording",
            _as_metadata(
                {
                    "clock_offset_s": repr(self.clock_offset_s),
                    "time_base": "log_time = (t_host_s + clock_offset_s) * 1e9; sequence = cycle mod 2**32",
                    "compensation": self.compensator.describe(),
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
        self._pending_link: list[np.ndarray] = []
        self._pending_missing = 0
        self._pending_lost = 0
        self.sync()

    def _register_cdr_channels(self) -> dict[str, int]:
        schema_ids = {
            ros_type: self._writer.register_schema(ros_type, SchemaEncoding.ROS2, msgdef.encode())
            for ros_type, msgdef in ch.MSGDEFS.items()
        }
        return {
            c.topic: self._writer.register_channel(
                c.topic, MessageEncoding.CDR, schema_ids[c.ros_type], {"offered_qos_profiles": ch.OFFERED_QOS_PROFILES}
            )
            for c in ch.CDR_CHANNELS
        }

    def _register_json_channels(self) -> dict[str, int]:
        ids = {}
        for c in ch.JSON_CHANNELS:
            schema_id = self._writer.register_schema(c.schema_name, SchemaEncoding.JSONSchema, json.dumps(c.schema).encode())
            ids[c.topic] = self._writer.register_channel(c.topic, MessageEncoding.JSON, schema_id)
        return ids

    def _check_open(self) -> None:
        if self._closed:
            raise RecordingError(f"episode file {self.path} is already closed")

    def log_time_ns(self, t_host_s: np.ndarray) -> np.ndarray:
        """Host monotonic seconds to Unix nanoseconds (integer offset: float64 cannot hold 1e18 ns to 1 ns)."""
        return np.rint(np.asarray(t_host_s, dtype=np.float64) * 1e9).astype(np.int64) + self._clock_offset_ns

    def _emit(self, channel: ch.CdrChannel, raw: np.ndarray, log_ns: np.ndarray, seq: np.ndarray) -> None:
        self._writer.add_message_block(self._cdr_ids[channel.topic], log_ns, seq, raw)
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

        self._write_joints(records, log_ns, seq)
        self._write_poses(records, log_ns, seq)
        self._write_robot_wrenches(records, log_ns, seq)
        self._write_ft(records, log_ns, seq)
        self._pending_link.append(records)
        self._pending_missing += missing
        self._pending_lost += ring_lost
        if sum(len(b) for b in self._pending_link) >= LINK_JSON_CYCLES:
            self._flush_link_json()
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
        R, p = fri_frames_to_rotation_translation(np.concatenate([r[column] for _, column in poses]))
        q = rotation_to_quaternion_xyzw(R)
        for k, (channel, _) in enumerate(poses):
            raw, f = self._batch(channel, log_ns)
            f["position"] = p[k * n : (k + 1) * n]
            f["orientation"] = q[k * n : (k + 1) * n]
            self._emit(channel, raw, log_ns, seq)

    def _write_robot_wrenches(self, r: np.ndarray, log_ns: np.ndarray, seq: np.ndarray) -> None:
        for channel, column in ((ch.WRENCH_KRC_ESTIMATE, "est_ext_tcp_ft"), (ch.WRENCH_SETPOINT, "setpoint_tcp_ft")):
            w = wrench_from_fri_order(r[column])
            raw, f = self._batch(channel, log_ns)
            f["force"] = w[:, :3]
            f["torque"] = w[:, 3:]
            self._emit(channel, raw, log_ns, seq)

    def _write_ft(self, r: np.ndarray, log_ns: np.ndarray, seq: np.ndarray) -> None:
        valid = r["ft_valid"] != 0
        if not valid.any():
            return
        rv = r[valid]
        log_v, seq_v = log_ns[valid], seq[valid]
        stamp = self.log_time_ns(rv["ft_t_host_s"])
        R_base_flange, _ = fri_frames_to_rotation_translation(rv["msr_cart_pos"])
        comp_sensor, comp_base = self.compensator.compensate(rv["ft_wrench"], R_base_flange)
        for channel, wrench in ((ch.FT_RAW, rv["ft_wrench"]), (ch.FT_COMPENSATED_SENSOR, comp_sensor), (ch.FT_COMPENSATED_BASE, comp_base)):
            raw, f = self._batch(channel, stamp)
            f["force"] = wrench[:, :3]
            f["torque"] = wrench[:, 3:]
            self._emit(channel, raw, log_v, seq_v)

    def _write_json(self, channel: ch.JsonChannel, log_ns: int, payload: dict) -> None:
        cid = self._json_ids[channel.topic]
        self._writer.add_message(cid, log_ns, json.dumps(payload, separators=(",", ":")).encode())
        self.messages_written += 1

    def _flush_link_json(self) -> None:
        """Write the per-cycle link state and statistics of the cycles gathered since the last call."""
        if not self._pending_link:
            return
        r = np.concatenate(self._pending_link)
        missing, ring_lost = self._pending_missing, self._pending_lost
        self._pending_link, self._pending_missing, self._pending_lost = [], 0, 0
        t0 = int(self.log_time_ns(r["t_host_s"][:1])[0])
        self._write_json(ch.LINK_CYCLES, t0, {name: r[name].tolist() for name in ch.LINK_CYCLE_COLUMNS})
        latency = r["answer_latency_s"]
        self._write_json(
            ch.LINK_STATISTICS,
            t0,
            {
                "first_cycle": int(r["cycle"][0]),
                "last_cycle": int(r["cycle"][-1]),
                "cycles": len(r),
                "missing_cycles": missing,
                "ring_lost": int(ring_lost),
                "answer_latency_mean_s": float(latency.mean()),
                "answer_latency_max_s": float(latency.max()),
                "quality_min": int(r["quality"].min()),
                "mode": int(r["mode"][-1]),
                "safety_flags_any": int(np.bitwise_or.reduce(r["safety_flags"])),
                "ft_samples": int(np.count_nonzero(r["ft_valid"])),
                "ft_saturated": int(np.count_nonzero(r["ft_saturated"])),
            },
        )

    def _write_mode_changes(self, r: np.ndarray) -> None:
        modes = r["mode"].astype(np.int64)
        previous = np.concatenate(([self._last_mode if self._last_mode is not None else -1], modes[:-1]))
        for i in np.flatnonzero(modes != previous):
            old = int(previous[i])
            self.write_event(
                "mode_change",
                float(r["t_host_s"][i]),
                {"cycle": int(r["cycle"][i]), "from": None if old < 0 else old, "to": int(modes[i])},
            )
        self._last_mode = int(modes[-1])

    def write_event(self, kind: str, t_host_s: float, data: dict) -> None:
        """An event at host monotonic time ``t_host_s`` (mode change, operator entry, annotation...)."""
        self._check_open()
        if not kind:
            raise RecordingError("an event needs a kind")
        t = int(self.log_time_ns(np.array([t_host_s]))[0])
        self._write_json(ch.EVENTS, t, {"kind": kind, "t_host_s": float(t_host_s), "data": data})

    def add_metadata(self, name: str, values: dict) -> None:
        self._check_open()
        self._writer.add_metadata(name, _as_metadata(values))

    def sync(self) -> None:
        """Close the open chunk, write it out and fsync: what is written now survives a crash."""
        self._check_open()
        self._flush_link_json()
        self._writer.flush()
        os.fsync(self._file.fileno())

    def summary(self) -> dict:
        return {
            "cycles": self.cycles_written,
            "messages": self.messages_written,
            "first_cycle": self.first_cycle,
            "last_cycle": self.last_cycle,
            "missing_cycles": self.missing_cycles,
            "ring_lost": self.ring_lost,
        }

    def close(self, end_metadata: dict | None = None) -> Path:
        """Write the end-of-episode metadata, the summary and the footer; fsync; return the path."""
        if self._closed:
            return self.path
        self._flush_link_json()
        self._writer.add_metadata("episode_end", _as_metadata({**self.summary(), **(end_metadata or {})}))
        self._writer.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        self._closed = True
        return self.path
