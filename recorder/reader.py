"""Reading an episode back as aligned numpy arrays (metres, radians, newtons, seconds).

:func:`load_episode` returns one row per recorded link cycle, with both
clocks: ``t_s`` the host's (receive times) and ``krc_t_s`` the robot
controller's (its cycle counter, lost measurements included: the robot's
time). With ``rate_hz`` (or :meth:`Episode.on_controller_clock`) every
stream is put on the CONTROLLER clock: one row per controller cycle, or
frames ``k / rate_hz``; a row that falls into a gap of the controller clock
(lost measurements) is interpolated and flagged in ``interpolated``, never
hidden. Vectors interpolate linearly, quaternions by normalised linear
interpolation of sign-aligned quaternions (exact enough at 1 kHz), integer
streams hold the previous cycle. Wrenches are ``[fx, fy, fz, tx, ty, tz]``;
quaternions ``[x, y, z, w]``, sign-continuous along the episode (the file's
messages have ``w >= 0``; near ``w = 0`` that would jump between q and -q).

F/T samples are put on the controller clock by their host stamps (mapped
through each cycle's pair of host receive time and controller time) and
resampled at the cycles' controller times
(:func:`calibration.clock_alignment.align_to_cycles`); ``ft_valid`` says
which cycles the link collected a sample in.

Messages are decoded column-wise with the recorder's fixed CDR layouts (the
file's schema names and message sizes are checked), which is ~100x faster
than decoding them one by one. Files written before the link state became a
ROS 2 type (JSON ``/link/cycles`` and ``/events``) still read; their
filtered F/T wrench is computed on load with the recorder's filter.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap.well_known import MessageEncoding

from calibration.clock_alignment import align_to_cycles
from calibration.frames import sign_continuous
from calibration.filters import SteadyStateWrenchKalman
from recorder import channels as ch
from recorder.ros2_types import CdrReader

FT_MAX_GAP_CYCLES = 2.5  # an F/T value farther than this from every sample is interpolated over the gap


class EpisodeReadError(RuntimeError):
    """An episode file that is not a recorder file or misses a stream."""


@dataclass
class Episode:
    """Aligned arrays of one episode, all with the same first dimension N."""

    t_s: np.ndarray  # (N,) seconds since the first cycle, host clock (resampled: interpolated at each row)
    krc_t_s: np.ndarray  # (N,) seconds since the first cycle on the robot controller's clock
    cycle: np.ndarray  # (N,) link cycle counter (native) or the cycle held at the row (resampled)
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
    wrench_ft_filtered: np.ndarray  # (N, 6) compensated and Kalman filtered, sensor frame
    wrench_ft_filtered_base: np.ndarray  # (N, 6) the same in base axes (torque about the sensor origin)
    ft_valid: np.ndarray  # (N,) bool: the link collected an F/T sample in this row's cycle (resampled: the one held)
    joint_position_rad: np.ndarray  # (N, 7)
    joint_commanded_rad: np.ndarray  # (N, 7)
    joint_torque_nm: np.ndarray  # (N, 7)
    joint_external_torque_nm: np.ndarray  # (N, 7)
    interpolated: np.ndarray  # (N,) bool: a row inside a controller-clock gap, interpolated (never on native rows)
    cycle_s: float = 0.001  # the controller's cycle
    t0_host_s: float = 0.0  # host monotonic time of the first cycle
    rate_hz: float | None = None  # None: the recorded cycles; else rows on the controller clock at this rate
    metadata: dict = field(default_factory=dict)  # metadata record name -> {key: value}
    events: list = field(default_factory=list)  # {"kind", "t_host_s", "data", "t_s"}

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def array_names(self) -> list[str]:
        return [f.name for f in fields(self) if isinstance(getattr(self, f.name), np.ndarray)]

    @property
    def controller_cycles(self) -> int:
        """Controller cycles from the first recorded cycle to the last, lost ones included."""
        return int(np.rint(self.krc_t_s[-1] / self.cycle_s)) + 1 if len(self) else 0

    def on_controller_clock(self, rate_hz: float | None = None) -> "Episode":
        """The episode on the controller's clock: one row per controller cycle (``rate_hz`` None),
        or frames ``k / rate_hz``. Rows in a controller-clock gap are interpolated and flagged."""
        if rate_hz is not None and not rate_hz > 0:
            raise EpisodeReadError(f"resampling rate must be positive, got {rate_hz}")
        if len(self) == 0:
            return replace(self, rate_hz=rate_hz or 1.0 / self.cycle_s)
        last_tick = int(np.rint(self.krc_t_s[-1] / self.cycle_s))
        if rate_hz is None:
            t = np.arange(last_tick + 1) * self.cycle_s
        else:
            t = np.arange(int(np.floor(last_tick * self.cycle_s * rate_hz + 1e-9)) + 1) / rate_hz
        return replace(self.at_controller_times(t), rate_hz=rate_hz or 1.0 / self.cycle_s)

    def at_controller_times(self, t: np.ndarray) -> "Episode":
        """Every stream at controller times ``t`` (s since the first cycle, clamped to the episode);
        rows not on a recorded cycle and inside a controller-clock gap are flagged ``interpolated``."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.krc_t_s[-1])
        ticks = np.rint(self.krc_t_s / self.cycle_s).astype(np.int64)
        keep = np.concatenate(([True], np.diff(ticks) > 0))  # a repeated sendSeqCount is one controller cycle
        ticks = ticks[keep]
        t_src = ticks * self.cycle_s
        tolerance = 1e-6 * self.cycle_s
        before = np.clip(np.searchsorted(t_src, t + tolerance, side="right") - 1, 0, len(t_src) - 1)
        after = np.minimum(before + 1, len(t_src) - 1)
        on_a_cycle = np.abs(t_src[before] - t) <= tolerance
        out = {"krc_t_s": t, "interpolated": ~on_a_cycle & (ticks[after] - ticks[before] > 1)}
        for name in self.array_names:
            if name in out:
                continue
            values = getattr(self, name)[keep]
            if values.dtype.kind in "iub":
                out[name] = values[before]
            elif name.endswith("quaternion_xyzw"):
                out[name] = _interp_quaternions(t_src, values, t)
            else:
                out[name] = _interp_columns(t_src, values, t)
        return replace(self, **out)


def _controller_clock(krc_seq: np.ndarray, krc_time_s: np.ndarray) -> tuple[np.ndarray, float]:
    """(controller time since the first cycle, cycle s) of a file without ``controller_time_s``:
    the u16 sequence numbers unwrapped (lost measurements included) times the cycle. The KRC's
    own float32 timestamp only gives the cycle; it is too coarse to count on after hours."""
    if len(krc_seq) < 2:
        return np.zeros(len(krc_seq)), 0.001
    steps = np.diff(krc_seq) % 0x10000
    ticks = np.concatenate(([0], np.cumsum(steps)))
    single = steps == 1
    dt = np.diff(krc_time_s)[single] if single.any() else np.diff(krc_time_s)
    cycle_s = round(float(np.median(dt)), 4) or 0.001
    return ticks * cycle_s, cycle_s


def _interp_columns(t_src: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    flat = values.reshape(len(values), -1)
    result = np.empty((len(t), flat.shape[1]))
    for j in range(flat.shape[1]):
        result[:, j] = np.interp(t, t_src, flat[:, j])
    return result.reshape((len(t),) + values.shape[1:])


def _interp_quaternions(t_src: np.ndarray, q: np.ndarray, t: np.ndarray) -> np.ndarray:
    out = _interp_columns(t_src, sign_continuous(q), t)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


_TOPIC_LAYOUTS = {c.topic: c for c in ch.CDR_CHANNELS}
_LEGACY_LINK_COLUMNS = ("cycle", "t_host_s", "krc_time_s", "krc_seq", "mode", "ft_t_host_s")


def _json_value(text: str):
    """An event value back from its text: JSON where it parses, else the string itself."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _decode_event(data: bytes) -> dict:
    reader = CdrReader(data)
    reader.header()
    kind = reader.string()
    t_host_s = reader.float64()
    return {"kind": kind, "t_host_s": t_host_s, "data": {key: _json_value(value) for key, value in reader.key_values()}}


def _read_raw(path: Path) -> tuple[dict, dict | None, dict, list]:
    """Per CDR topic: (payload bytes list, sequences list); legacy JSON link columns (None in
    current files); metadata; events."""
    payloads: dict[str, list[bytes]] = {t: [] for t in _TOPIC_LAYOUTS}
    sequences: dict[str, list[int]] = {t: [] for t in _TOPIC_LAYOUTS}
    legacy_link: dict[str, list] | None = None
    events: list = []
    with open(path, "rb") as f:
        try:
            reader = make_reader(f)
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                topic, json_encoded = channel.topic, channel.message_encoding == MessageEncoding.JSON
                if topic in payloads and not json_encoded:
                    expected = _TOPIC_LAYOUTS[topic]
                    if schema is None or schema.name != expected.ros_type or len(message.data) != expected.layout.size:
                        raise EpisodeReadError(f"{path}: {topic} is not the recorder's {expected.ros_type} layout")
                    payloads[topic].append(message.data)
                    sequences[topic].append(message.sequence)
                elif topic == ch.LINK_CYCLES.topic:  # written before LinkCycle: column-wise JSON batches
                    batch = json.loads(message.data)
                    legacy_link = legacy_link or {name: [] for name in _LEGACY_LINK_COLUMNS}
                    for name in _LEGACY_LINK_COLUMNS:
                        legacy_link[name].extend(batch[name])
                elif topic == ch.EVENTS.topic:
                    events.append(json.loads(message.data) if json_encoded else _decode_event(message.data))
        except EpisodeReadError:
            raise
        except Exception as error:  # noqa: BLE001 - mcap raises many types for a damaged file
            raise EpisodeReadError(f"{path}: cannot read MCAP ({type(error).__name__}: {error}); recover it first") from error
    return {t: (payloads[t], sequences[t]) for t in payloads}, legacy_link, metadata, events


def _decode(topic: str, raw: list[bytes]) -> np.ndarray:
    return _TOPIC_LAYOUTS[topic].layout.decode_batch(b"".join(raw))


def _link_columns(path: Path, streams: dict, legacy: dict | None) -> tuple[dict[str, np.ndarray], float]:
    """Per-cycle link columns sorted by cycle (cycle, t_host_s, controller_time_s, krc_seq, mode,
    ft_t_host_s) and the controller's cycle in seconds."""
    if legacy is not None:
        columns = {name: np.asarray(values) for name, values in legacy.items()}
    else:
        raw, _ = streams[ch.LINK_CYCLES.topic]
        columns = {name: np.asarray(_decode(ch.LINK_CYCLES.topic, raw)[name]) for name in ch.LINK_CYCLES.layout.dtype.names}
    if len(columns["cycle"]) == 0:
        raise EpisodeReadError(f"{path}: no link cycles recorded")
    order = np.argsort(columns["cycle"].astype(np.uint64), kind="stable")
    columns = {name: values[order] for name, values in columns.items()}
    if legacy is not None:
        columns["controller_time_s"], cycle_s = _controller_clock(columns["krc_seq"].astype(np.int64), columns["krc_time_s"].astype(float))
    else:
        steps = np.round(np.diff(columns["controller_time_s"]), 9)
        cycle_s = float(np.min(steps[steps > 0])) if np.any(steps > 0) else 0.001
    return columns, cycle_s


def load_episode(path: str | Path, rate_hz: float | None = None) -> Episode:
    """An episode file as aligned arrays: one row per recorded cycle, or with ``rate_hz`` on
    the controller clock at that rate (see :meth:`Episode.on_controller_clock`)."""
    path = Path(path)
    if not path.is_file():
        raise EpisodeReadError(f"no episode file {path}")
    streams, legacy, metadata, events = _read_raw(path)
    link, cycle_s = _link_columns(path, streams, legacy)
    cycle = link["cycle"].astype(np.int64)
    t_host = link["t_host_s"].astype(np.float64)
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
    krc_t_s = link["controller_time_s"].astype(np.float64)
    ft_idx, _ = rows(ch.FT_RAW.topic)
    ft_valid = np.zeros(n, dtype=bool)
    ft_valid[ft_idx] = True
    ft_on_controller_clock = _ft_clock_mapping(t_host, krc_t_s, link["ft_t_host_s"].astype(np.float64))

    def ft_samples(topic: str) -> tuple[np.ndarray, np.ndarray]:
        idx, values = rows(topic)
        order = np.argsort(idx, kind="stable")
        return idx[order], np.concatenate((values["force"], values["torque"]), axis=1)[order]

    def ft(idx: np.ndarray, w: np.ndarray) -> np.ndarray:
        return _ft_at_cycles(ft_on_controller_clock[idx], w, krc_t_s, cycle_s)

    def wrench(topic: str) -> np.ndarray:
        return np.concatenate((per_cycle(topic, "force"), per_cycle(topic, "torque")), axis=1)

    position = per_cycle(ch.TCP_POSE_MEASURED.topic, "position")
    quaternion = sign_continuous(per_cycle(ch.TCP_POSE_MEASURED.topic, "orientation"))
    compensated = {topic: ft_samples(topic) for topic in (ch.FT_RAW.topic, ch.FT_COMPENSATED_SENSOR.topic, ch.FT_COMPENSATED_BASE.topic)}
    if streams[ch.FT_FILTERED.topic][0]:
        filtered, filtered_base = ft_samples(ch.FT_FILTERED.topic), ft_samples(ch.FT_FILTERED_BASE.topic)
    else:
        filtered, filtered_base = _filter_legacy(compensated[ch.FT_COMPENSATED_SENSOR.topic], compensated[ch.FT_COMPENSATED_BASE.topic],
                                                 krc_t_s, cycle_s)
    ep = Episode(
        t_s=t_s,
        krc_t_s=krc_t_s,
        cycle=cycle,
        mode=link["mode"].astype(np.int64),
        position_m=position,
        quaternion_xyzw=quaternion,
        commanded_position_m=per_cycle(ch.TCP_POSE_COMMANDED.topic, "position"),
        commanded_quaternion_xyzw=sign_continuous(per_cycle(ch.TCP_POSE_COMMANDED.topic, "orientation")),
        setpoint_position_m=per_cycle(ch.TCP_POSE_SETPOINT.topic, "position"),
        setpoint_quaternion_xyzw=sign_continuous(per_cycle(ch.TCP_POSE_SETPOINT.topic, "orientation")),
        setpoint_wrench=wrench(ch.WRENCH_SETPOINT.topic),
        wrench_krc=wrench(ch.WRENCH_KRC_ESTIMATE.topic),
        wrench_ft_raw=ft(*compensated[ch.FT_RAW.topic]),
        wrench_ft_sensor=ft(*compensated[ch.FT_COMPENSATED_SENSOR.topic]),
        wrench_ft_base=ft(*compensated[ch.FT_COMPENSATED_BASE.topic]),
        wrench_ft_filtered=ft(*filtered),
        wrench_ft_filtered_base=ft(*filtered_base),
        ft_valid=ft_valid,
        joint_position_rad=per_cycle(ch.JOINT_STATES.topic, "position"),
        joint_commanded_rad=per_cycle(ch.JOINT_COMMANDED.topic, "position"),
        joint_torque_nm=per_cycle(ch.JOINT_STATES.topic, "effort"),
        joint_external_torque_nm=per_cycle(ch.JOINT_EXTERNAL_TORQUE.topic, "effort"),
        interpolated=np.zeros(n, dtype=bool),
        cycle_s=cycle_s,
        t0_host_s=float(t_host[0]),
        metadata=metadata,
        events=[{**e, "t_s": e["t_host_s"] - float(t_host[0])} for e in events],
    )
    return ep.on_controller_clock(rate_hz) if rate_hz is not None else ep


def _ft_clock_mapping(t_host: np.ndarray, controller_s: np.ndarray, ft_t_host: np.ndarray) -> np.ndarray:
    """Each cycle's F/T sample time on the controller clock: its host stamp mapped through the
    cycles' (host receive time, controller time) pairs, piecewise linearly. This holds whether
    the host clock runs with the controller's (real time) or stalls between cycles (lockstep)."""
    increasing = np.concatenate(([True], np.diff(t_host) > 0))
    return np.interp(ft_t_host, t_host[increasing], controller_s[increasing])


def _ft_at_cycles(sample_s: np.ndarray, wrenches: np.ndarray, cycle_controller_s: np.ndarray, cycle_s: float) -> np.ndarray:
    """F/T samples (controller time, (M, 6)) resampled at every cycle's controller time; cycles
    farther than FT_MAX_GAP_CYCLES from any sample interpolate across the gap."""
    increasing = np.concatenate(([True], np.diff(sample_s) > 0))
    sample_s, wrenches = sample_s[increasing], wrenches[increasing]
    if len(sample_s) < 2:
        return np.repeat(wrenches[:1], len(cycle_controller_s), axis=0) if len(sample_s) else np.zeros((len(cycle_controller_s), 6))
    aligned = align_to_cycles(sample_s, wrenches, cycle_controller_s, FT_MAX_GAP_CYCLES * cycle_s, method="linear")
    values = aligned.values
    if aligned.missing_count:
        values[~aligned.valid] = _interp_columns(sample_s, wrenches, cycle_controller_s[~aligned.valid])
    return values


def _filter_legacy(sensor: tuple[np.ndarray, np.ndarray], base: tuple[np.ndarray, np.ndarray], controller_s: np.ndarray,
                   cycle_s: float) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """A file from before /ft/wrench/filtered: the recorder's filter run over its compensated
    samples, in sensor axes and (an approximation while the wrist turns) in base axes."""
    idx = sensor[0]
    if len(idx) == 0:
        return sensor, base
    ticks = np.rint(controller_s / cycle_s).astype(np.int64)
    valid = np.zeros(len(ticks), dtype=bool)
    valid[idx] = True
    steps = np.concatenate(([0], np.diff(ticks)))

    def run(wrenches: np.ndarray) -> np.ndarray:
        samples = np.zeros((len(ticks), 6))
        samples[idx] = wrenches
        return SteadyStateWrenchKalman(dt_s=cycle_s).filter_cycles(samples, valid, steps)[idx]

    return (idx, run(sensor[1])), (base[0], run(base[1]))


def episode_metadata(path: str | Path) -> dict:
    """The metadata records of an episode file (name -> {key: value}), without reading messages."""
    with open(path, "rb") as f:
        try:
            return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
        except Exception as error:  # noqa: BLE001
            raise EpisodeReadError(f"{path}: cannot read MCAP metadata ({error}); recover it first") from error
