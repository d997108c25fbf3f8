"""The event log's link watcher (what the link did on its own, in the operator's words) and the
progress adapter of the scripted demonstrator."""
from dataclasses import dataclass, field, replace

import pytest

from appliance.emulation import DemonstratorProgress
from appliance.events import EventLog, LinkWatcher, abort_message
from drivers.fri.codec import FriState
from drivers.fri.link import TrajectoryState
from drivers.types import LinkMode, SafetyFlag


@dataclass(frozen=True)
class Status:  # the fields of drivers.fri.process.LinkStatus the watcher reads
    mode: LinkMode = LinkMode.HOLD
    link_lost: bool = False
    trajectory_id: int = 0
    trajectory_state: TrajectoryState = TrajectoryState.IDLE
    commanding: bool = True
    fri_state: int = FriState.CMD
    ft_connected: bool = True
    ft_error: str = ""
    stats: dict = field(default_factory=lambda: {"link_losses": 0})


def watcher(flags: int = 0):
    log = EventLog()
    left, stops = [], []
    w = LinkWatcher(log, status=lambda: None, latest_flags=lambda: flags, link_loss_timeout_s=0.1, stop_force_n=200.0,
                    on_mode_left=lambda *a: left.append(a), on_link_estop=stops.append)
    return w, log, left, stops


def messages(log) -> list[str]:
    return [e.message for e in log.since(0)]


def test_a_lost_and_regained_link_is_told_with_its_length_and_what_it_did_to_teach_mode():
    w, log, left, _ = watcher()
    teach = Status(mode=LinkMode.TEACH)
    w.check(teach)
    w.check(replace(teach, link_lost=True, stats={"link_losses": 1}))
    w.check(Status(mode=LinkMode.HOLD, stats={"link_losses": 1}))
    got = messages(log)
    assert got[0].startswith("the link to the robot is lost: no measurement for 0.1 s")
    assert got[1].startswith("the link to the robot was lost for 0.") and "teach mode ended" in got[1]
    assert any("teach mode ended: the link to the robot was lost" in m for m in got)
    assert left == [(LinkMode.TEACH, LinkMode.HOLD, "the link to the robot was lost")]
    assert [e.level for e in log.since(0)][:2] == ["error", "warning"]


def test_a_link_loss_shorter_than_a_poll_is_still_told_from_the_counter():
    w, log, _, _ = watcher()
    w.check(Status())
    w.check(Status(stats={"link_losses": 1}))
    assert messages(log) == ["the link to the robot was lost for 0.1 s: the arm holds"]


def test_an_aborted_motion_is_said_in_words_not_codes():
    w, log, _, _ = watcher()
    w.check(Status(mode=LinkMode.EXECUTE, trajectory_id=4, trajectory_state=TrajectoryState.RUNNING))
    w.check(Status(mode=LinkMode.HOLD, trajectory_id=4, trajectory_state=TrajectoryState.ABORTED_WATCHDOG))
    assert messages(log) == ["the motion stopped: the setpoints stopped arriving in time (the computer was too "
                             "busy); the arm holds: run it again"]
    assert "aborted_" not in abort_message(TrajectoryState.ABORTED_LINK_LOSS, "the stroke")


def test_changes_the_appliance_asked_for_are_not_surprises():
    w, log, left, _ = watcher()
    w.check(Status(mode=LinkMode.TEACH))
    w.expect(LinkMode.HOLD)
    w.check(Status(mode=LinkMode.HOLD))
    w.check(Status(mode=LinkMode.EXECUTE, trajectory_id=1, trajectory_state=TrajectoryState.RUNNING))
    w.check(Status(mode=LinkMode.HOLD, trajectory_id=1, trajectory_state=TrajectoryState.DONE))
    assert messages(log) == [] and left == []


def test_an_estop_the_force_guard_latched_names_the_guard_and_the_limit():
    w, log, _, stops = watcher(flags=int(SafetyFlag.FORCE_LIMIT_STOP))
    w.check(Status(mode=LinkMode.HOLD))
    w.check(Status(mode=LinkMode.STOPPED))
    (event,) = log.since(0)
    assert event.kind == "estop" and event.level == "error" and event.who == "the link's safety guard"
    assert "beyond the 200 N stop limit" in event.message
    assert stops == ["the measured contact force went beyond the 200 N stop limit"]


def test_the_sensor_going_away_and_coming_back_is_told():
    w, log, _, _ = watcher()
    w.check(Status())
    w.check(Status(ft_connected=False, ft_error="CAN bus off"))
    w.check(Status())
    assert messages(log) == ["the F/T sensor stopped answering: CAN bus off", "the F/T sensor answers again"]


def test_the_event_log_keeps_the_last_events_in_order():
    log = EventLog(size=100)
    for i in range(150):
        log.add("mode", f"m{i}")
    kept = log.since(0)
    assert len(kept) == 100 and kept[0].message == "m50" and kept[-1].seq == 150
    assert [e.message for e in log.since(148)] == ["m148", "m149"]
    with pytest.raises(ValueError):
        log.add("mode", "x", level="fatal")


def test_demonstrator_progress_rises_through_its_phases_and_never_goes_back():
    seen = []
    report = DemonstratorProgress(lambda f, m: seen.append(f))
    for phase, fraction in (("carry", 0.0), ("carry", 1.0), ("carry", 0.0), ("carry", 0.66), ("set down", 0.5),
                            ("stroke", 0.1), ("stroke", 0.9), ("lift", 0.5), ("done", 1.0)):
        report(phase, fraction)
    assert seen == sorted(seen) and seen[-1] == 1.0 and seen[1] == pytest.approx(0.2)
