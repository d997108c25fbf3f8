"""Reading an episode back as aligned numpy arrays (metres, radians, newtons, seconds).

:func:`load_episode` returns one row per recorded link cycle (the native
clock; cycles without an F/T sample get F/T values interpolated in time and
``ft_valid`` False), or, with ``rate_hz``, every stream resampled onto a
uniform clock ``t_s = k / rate_hz`` from the first cycle: linear
interpolation for vectors, normalised linear interpolation of sign-aligned
quaternions (exact enough at 1 kHz source rate), zero-order hold for
integer streams. Wrenches are ``[fx, fy, fz, tx, ty, tz]``; quaternions
``[x, y, z, w]``, sign-continuous along the episode (the file's messages
have ``w >= 0``; near ``w = 0`` that would jump between q and -q).

Messages are decoded column-wise with the recorder's fixed CDR layouts (the
file's schema names and message sizes are checked), which is ~100x faster
than decoding them one by one; :class:`JsonDecoderFactory` lets
``mcap``'s generic reader decode the JSON channels too.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Callable

import numpy as np
from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import make_reader
from mcap.records import Schema
from mcap.well_known import MessageEncoding

from recorder import channels as ch


class EpisodeReadError(RuntimeError):
    """An episode file that is not a recorder file or misses a stream."""


class JsonDecoderFactory(McapDecoderFactory):
    """Decodes ``json`` channels for ``mcap.reader.make_reader(..., decoder_factories=[...])``."""

    def decoder_for(self, message_encoding: str, schema: Schema | None) -> Callable[[bytes], dict] | None:
        if message_encoding != MessageEncoding.JSON:
            return None
        return lambda data: json.loads(data)


@dataclass
class Episode:
    """Aligned arrays of one episode, all with the same first dimension N."""

    t_s: np.ndarray  # (N,) seconds since the first cycle, host clock
    krc_t_s: np.ndarray  # (N,) seconds since the first cycle on the robot controller's clock
    cycle: np.ndarray  # (N,) link cycle counter (native) or the cycle held at t_s (resampled)
    mode: np.ndarray  # (N,) LinkMode
    position_m: np.ndarray  # (N, 3) measured TCP position in base
    quaternion_xyzw: np.ndarray  # (N, 4) measured TCP orientation in base
    commanded_position_m: np.ndarray
    commanded_quaternion_xyzw: np.ndarray
    setpoint_position_m: np.ndarray  # what each cycle commanded
    setpoint_quaternion_xyzw: np.ndarray
    setpoint_wrench: np.ndarray  # (N, 6) force/torque setpoint, task frame
    wrench_krc: np.ndarray  # (N, 6) KRC external wrench estimate, task frame
    wrench_ft_raw: np.ndarray  # (N, 6) tared F/T wrench, sensor frame
    wrench_ft_sensor: np.ndarray  # (N, 6) compensated, sensor frame
    wrench_ft_base: np.ndarray  # (N, 6) compensated, base axes
    ft_valid: np.ndarray  # (N,) bool: an F/T sample belongs to this row (native) / nearest cycle had one
    joint_position_rad: np.ndarray  # (N, 7)
    joint_commanded_rad: np.ndarray  # (N, 7)
    joint_torque_nm: np.ndarray  # (N, 7)
    joint_external_torque_nm: np.ndarray  # (N, 7)
    t0_host_s: float = 0.0  # host monotonic time of the first cycle
    rate_hz: float | None = None  # None: native cycle clock
    metadata: dict = field(default_factory=dict)  # metadata record name -> {key: value}
    events: list = field(default_factory=list)  # {"kind", "t_host_s", "data", "t_s"}

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def array_names(self) -> list[str]:
        return [f.name for f in fields(self) if isinstance(getattr(self, f.name), np.ndarray)]

    def resample(self, rate_hz: float) -> "Episode":
        """The episode on a uniform clock ``k / rate_hz`` spanning the recorded cycles."""
        if rate_hz <= 0:
            raise EpisodeReadError(f"resampling rate must be positive, got {rate_hz}")
        if len(self) == 0:
            return replace(self, rate_hz=rate_hz)
        t = np.arange(0.0, self.t_s[-1] + 0.5 / rate_hz, 1.0 / rate_hz)
        t = t[t <= self.t_s[-1] + 1e-9]
        # 1 ns tolerance: a grid point equal to a cycle time up to rounding holds that cycle.
        hold = np.clip(np.searchsorted(self.t_s, t + 1e-9, side="right") - 1, 0, len(self) - 1)
        out = {}
        for name in self.array_names:
            values = getattr(self, name)
            if name == "t_s":
                out[name] = t
            elif values.dtype.kind in "iub":
                out[name] = values[hold]
            elif name.endswith("quaternion_xyzw"):
                out[name] = _interp_quaternions(self.t_s, values, t)
            else:
                out[name] = _interp_columns(self.t_s, values, t)
        return replace(self, rate_hz=rate_hz, **out)


def _controller_clock(krc_seq: np.ndarray, krc_time_s: np.ndarray) -> np.ndarray:
    """The controller's time since the first cycle: its u16 sequence numbers
    unwrapped (lost measurements included) times its cycle. The KRC's own
    float32 timestamp only gives the cycle; it is too coarse to count on after
    hours. In lockstep this clock, not the host's, is the robot's time."""
    if len(krc_seq) < 2:
        return np.zeros(len(krc_seq))
    steps = np.diff(krc_seq) % 0x10000
    ticks = np.concatenate(([0], np.cumsum(steps)))
    single = steps == 1
    dt = np.diff(krc_time_s)[single] if single.any() else np.diff(krc_time_s)
    cycle_s = round(float(np.median(dt)), 4) or 0.001
    return ticks * cycle_s


def _interp_columns(t_src: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    flat = values.reshape(len(values), -1)
    result = np.empty((len(t), flat.shape[1]))
    for j in range(flat.shape[1]):
        result[:, j] = np.interp(t, t_src, flat[:, j])
    return result.reshape((len(t),) + values.shape[1:])


def sign_continuous(q: np.ndarray) -> np.ndarray:
    """Quaternions with each one flipped to the hemisphere of its predecessor (q and -q are one rotation)."""
    aligned = np.array(q, dtype=np.float64)
    if len(aligned) > 1:
        flips = np.cumsum(np.einsum("ij,ij->i", aligned[1:], aligned[:-1]) < 0) % 2
        aligned[1:][flips == 1] *= -1.0
    return aligned


def _interp_quaternions(t_src: np.ndarray, q: np.ndarray, t: np.ndarray) -> np.ndarray:
    out = _interp_columns(t_src, sign_continuous(q), t)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


_TOPIC_LAYOUTS = {c.topic: c for c in ch.CDR_CHANNELS}


def _read_raw(path: Path) -> tuple[dict, dict, dict, list]:
    """Per CDR topic: (payload bytes list, sequences list); link cycles; metadata; events."""
    payloads: dict[str, list[bytes]] = {t: [] for t in _TOPIC_LAYOUTS}
    sequences: dict[str, list[int]] = {t: [] for t in _TOPIC_LAYOUTS}
    link_cycles: dict[str, list] = {name: [] for name in ch.LINK_CYCLE_COLUMNS}
    events: list = []
    with open(path, "rb") as f:
        try:
            reader = make_reader(f)
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                topic = channel.topic
                if topic in payloads:
                    expected = _TOPIC_LAYOUTS[topic]
                    if schema is None or schema.name != expected.ros_type or len(message.data) != expected.layout.size:
                        raise EpisodeReadError(f"{path}: {topic} is not the recorder's {expected.ros_type} layout")
                    payloads[topic].append(message.data)
                    sequences[topic].append(message.sequence)
                elif topic == ch.LINK_CYCLES.topic:
                    batch = json.loads(message.data)
                    for name in ch.LINK_CYCLE_COLUMNS:
                        link_cycles[name].extend(batch[name])
                elif topic == ch.EVENTS.topic:
                    events.append(json.loads(message.data))
        except EpisodeReadError:
            raise
        except Exception as error:  # noqa: BLE001 - mcap raises many types for a damaged file
            raise EpisodeReadError(f"{path}: cannot read MCAP ({type(error).__name__}: {error}); recover it first") from error
    return {t: (payloads[t], sequences[t]) for t in payloads}, link_cycles, metadata, events


def _decode(topic: str, raw: list[bytes]) -> np.ndarray:
    return _TOPIC_LAYOUTS[topic].layout.decode_batch(b"".join(raw))


def load_episode(path: str | Path, rate_hz: float | None = None) -> Episode:
    """An episode file as aligned arrays (native cycle clock, or resampled to ``rate_hz``)."""
    path = Path(path)
    if not path.is_file():
        raise EpisodeReadError(f"no episode file {path}")
    streams, link, metadata, events = _read_raw(path)
    if not link["cycle"]:
        raise EpisodeReadError(f"{path}: no link cycles recorded")
    order = np.argsort(np.asarray(link["cycle"], dtype=np.uint64), kind="stable")
    cycle = np.asarray(link["cycle"], dtype=np.int64)[order]
    t_host = np.asarray(link["t_host_s"], dtype=np.float64)[order]
    mode = np.asarray(link["mode"], dtype=np.int64)[order]
    n = len(cycle)
    seq_of_row = cycle & 0xFFFFFFFF

    def rows(topic: str) -> tuple[np.ndarray, np.ndarray]:
        raw, seq = streams[topic]
        if not raw:
            raise EpisodeReadError(f"{path}: stream {topic} is empty")
        values = _decode(topic, raw)
        idx = np.searchsorted(seq_of_row, np.asarray(seq, dtype=np.int64))
        idx = np.clip(idx, 0, n - 1)
        keep = seq_of_row[idx] == np.asarray(seq, dtype=np.int64)
        return idx[keep], values[keep]

    def per_cycle(topic: str, name: str) -> np.ndarray:
        idx, values = rows(topic)
        column = values[name]
        if len(idx) != n:
            raise EpisodeReadError(f"{path}: {topic} has {len(idx)} messages for {n} cycles")
        out = np.empty((n,) + column.shape[1:])
        out[idx] = column
        return out

    t_s = t_host - t_host[0]
    krc_t_s = _controller_clock(np.asarray(link["krc_seq"], dtype=np.int64)[order],
                                np.asarray(link["krc_time_s"], dtype=np.float64)[order])
    ft_idx, ft_raw = rows(ch.FT_RAW.topic)
    ft_valid = np.zeros(n, dtype=bool)
    ft_valid[ft_idx] = True

    def ft(topic: str) -> np.ndarray:
        idx, values = rows(topic)
        order = np.argsort(idx, kind="stable")
        idx = idx[order]
        w = np.concatenate((values["force"], values["torque"]), axis=1)[order]
        return w if len(idx) == n else _interp_columns(t_s[idx], w, t_s)

    def wrench(topic: str) -> np.ndarray:
        return np.concatenate((per_cycle(topic, "force"), per_cycle(topic, "torque")), axis=1)

    ep = Episode(
        t_s=t_s,
        krc_t_s=krc_t_s,
        cycle=cycle,
        mode=mode,
        position_m=per_cycle(ch.TCP_POSE_MEASURED.topic, "position"),
        quaternion_xyzw=sign_continuous(per_cycle(ch.TCP_POSE_MEASURED.topic, "orientation")),
        commanded_position_m=per_cycle(ch.TCP_POSE_COMMANDED.topic, "position"),
        commanded_quaternion_xyzw=sign_continuous(per_cycle(ch.TCP_POSE_COMMANDED.topic, "orientation")),
        setpoint_position_m=per_cycle(ch.TCP_POSE_SETPOINT.topic, "position"),
        setpoint_quaternion_xyzw=sign_continuous(per_cycle(ch.TCP_POSE_SETPOINT.topic, "orientation")),
        setpoint_wrench=wrench(ch.WRENCH_SETPOINT.topic),
        wrench_krc=wrench(ch.WRENCH_KRC_ESTIMATE.topic),
        wrench_ft_raw=ft(ch.FT_RAW.topic),
        wrench_ft_sensor=ft(ch.FT_COMPENSATED_SENSOR.topic),
        wrench_ft_base=ft(ch.FT_COMPENSATED_BASE.topic),
        ft_valid=ft_valid,
        joint_position_rad=per_cycle(ch.JOINT_STATES.topic, "position"),
        joint_commanded_rad=per_cycle(ch.JOINT_COMMANDED.topic, "position"),
        joint_torque_nm=per_cycle(ch.JOINT_STATES.topic, "effort"),
        joint_external_torque_nm=per_cycle(ch.JOINT_EXTERNAL_TORQUE.topic, "effort"),
        t0_host_s=float(t_host[0]),
        metadata=metadata,
        events=[{**e, "t_s": e["t_host_s"] - float(t_host[0])} for e in events],
    )
    return ep.resample(rate_hz) if rate_hz is not None else ep


def episode_metadata(path: str | Path) -> dict:
    """The metadata records of an episode file (name -> {key: value}), without reading messages."""
    with open(path, "rb") as f:
        try:
            return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
        except Exception as error:  # noqa: BLE001
            raise EpisodeReadError(f"{path}: cannot read MCAP metadata ({error}); recover it first") from error
