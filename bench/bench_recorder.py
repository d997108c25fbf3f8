"""Recorder throughput and CPU share at 1 kHz.

BENCH recorder_msgs_per_s        messages converted + written per CPU second (batches of 20 cycles, fsync every 100 cycles)
BENCH recorder_cycles_per_s      link cycles per CPU second, and the headroom over the 1 kHz need
BENCH mcap_ros2_writer_msgs_per_s   baseline: mcap_ros2.writer.Writer.write_message on the same messages
BENCH recorder_cpu_share_1khz    recorder thread CPU time / wall time, live at 1 kHz (time.thread_time)

Run: .venv/bin/python bench/bench_recorder.py [--live-seconds S]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from mcap_ros2.writer import Writer as Ros2Writer
from scipy.spatial.transform import Rotation

from drivers.fri.codec import frames_to_rotations_positions
from drivers.ring import ShmRing
from drivers.types import CYCLE_SAMPLE_DTYPE
from recorder import channels as ch
from recorder.mcap_writer import EpisodeWriter
from recorder.recorder import Recorder
from recorder.synthetic import SyntheticLink, synthetic_cycles

BATCH_CYCLES = 20  # what a 20 ms poll drains at 1 kHz
SYNC_EVERY_CYCLES = 100  # the 0.1 s sync period at 1 kHz


def bench_writer(work_dir: Path, cycles: int) -> tuple[float, float]:
    records = synthetic_cycles(0, cycles)
    writer = EpisodeWriter(work_dir / "throughput.mcap", {"task": "bench"}, clock_offset_s=1.7e9)
    t0 = time.process_time()
    for start in range(0, cycles, BATCH_CYCLES):
        writer.write_cycles(records[start : start + BATCH_CYCLES])
        if (start + BATCH_CYCLES) % SYNC_EVERY_CYCLES == 0:
            writer.sync()
    writer.close()
    cpu = time.process_time() - t0
    return writer.messages_written / cpu, cycles / cpu


def bench_mcap_ros2_baseline(work_dir: Path, cycles: int) -> float:
    """The same per-cycle messages through mcap_ros2's generic writer (dict messages)."""
    records = synthetic_cycles(0, cycles)
    R, p = frames_to_rotations_positions(records["msr_cart_pos"])
    q = Rotation.from_matrix(R).as_quat(canonical=True)
    with open(work_dir / "baseline.mcap", "wb") as f:
        writer = Ros2Writer(f)
        schemas = {t: writer.register_msgdef(t.replace("/msg/", "/"), d) for t, d in ch.MSGDEFS.items()}
        per_cycle = ch.CDR_CHANNELS
        messages = 0
        t0 = time.process_time()
        for i in range(cycles):
            stamp = {"sec": 1_700_000_000 + i // 1000, "nanosec": (i % 1000) * 1_000_000}
            log_ns = 1_700_000_000_000_000_000 + i * 1_000_000
            for c in per_cycle:
                header = {"stamp": stamp, "frame_id": c.frame_id}
                if c.ros_type == ch.JOINT_STATE:
                    msg = {"header": header, "name": list(ch.JOINT_NAMES), "position": records["msr_jnt_pos"][i].tolist(), "velocity": [], "effort": []}
                elif c.ros_type == ch.POSE_STAMPED:
                    x, y, z = p[i].tolist()
                    qx, qy, qz, qw = q[i].tolist()
                    msg = {"header": header, "pose": {"position": {"x": x, "y": y, "z": z}, "orientation": {"x": qx, "y": qy, "z": qz, "w": qw}}}
                else:
                    fx, fy, fz, tx, ty, tz = records["ft_wrench"][i].tolist()
                    msg = {"header": header, "wrench": {"force": {"x": fx, "y": fy, "z": fz}, "torque": {"x": tx, "y": ty, "z": tz}}}
                writer.write_message(c.topic, schemas[c.ros_type], msg, log_time=log_ns, sequence=i)
                messages += 1
        writer.finish()
        cpu = time.process_time() - t0
    return messages / cpu


def bench_live(work_dir: Path, seconds: float) -> tuple[float, int, int]:
    ring = ShmRing(CYCLE_SAMPLE_DTYPE, 4096, create=True)
    link = SyntheticLink(ring).start()
    try:
        recorder = Recorder(work_dir / "live", ring=ring)
        recorder.start_episode("demonstration", task="bench")
        t0 = time.monotonic()
        time.sleep(seconds)
        recorder.stop()
        wall = time.monotonic() - t0
        status = recorder.status()
    finally:
        link.stop()
        ring.close()
    return status.thread_cpu_s / wall, status.cycles, status.missing_cycles + status.ring_lost


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cycles", type=int, default=30_000)
    parser.add_argument("--baseline-cycles", type=int, default=3_000)
    parser.add_argument("--live-seconds", type=float, default=20.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        msgs_per_s, cycles_per_s = bench_writer(work, args.cycles)
        baseline = bench_mcap_ros2_baseline(work, args.baseline_cycles)
        share, cycles, lost = bench_live(work, args.live_seconds)
    msgs_per_cycle = msgs_per_s / cycles_per_s
    print(f"BENCH recorder_msgs_per_s {msgs_per_s:.0f} msg/s")
    print(f"BENCH recorder_cycles_per_s {cycles_per_s:.0f} cycles/s")
    print(f"BENCH recorder_headroom_over_1khz {cycles_per_s / 1000.0:.1f} x")
    print(f"BENCH recorder_msgs_per_cycle {msgs_per_cycle:.2f} msg")
    print(f"BENCH mcap_ros2_writer_msgs_per_s {baseline:.0f} msg/s")
    print(f"BENCH recorder_vs_mcap_ros2_writer {msgs_per_s / baseline:.1f} x")
    print(f"BENCH recorder_cpu_share_1khz {100.0 * share:.2f} %")
    print(f"BENCH recorder_live_cycles {cycles} cycles")
    print(f"BENCH recorder_live_lost_cycles {lost} cycles")


if __name__ == "__main__":
    main()
