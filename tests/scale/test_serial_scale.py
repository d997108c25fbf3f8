"""The scale driver over a real pseudo-terminal: against the emulated MT-SICS balance, a silent
port, a missing port, and a balance streaming continuous output."""
import os
import threading
import time
import tty

import pytest

from drivers.scale import (ScaleOverload, ScalePortError, ScaleProtocolError, ScaleRefused, ScaleSettings,
                           ScaleTimeout, ScaleUnstable, open_scale)
from sim.planing.balance import BalancePan, MtSicsBalance


@pytest.fixture
def balance():
    pan = BalancePan(tray_g=12.5, settle_s=0.15, settle_tau_s=0.03, tip_delay_s=0.1, noise_g=0.0)
    server = MtSicsBalance(pan, stability_timeout_s=0.5).start()
    yield server
    server.stop()


def connect(path, **settings):
    return open_scale(ScaleSettings(port=path, reply_timeout_s=settings.pop("reply_timeout_s", 2.0), **settings))


def test_zero_the_tray_then_the_chips_tipped_in_are_weighed(balance):
    with connect(balance.device_path) as scale:
        assert scale.reset() == "EMU-0000001"
        assert scale.stable_grams(2.0) == pytest.approx(12.5)  # the tray, before zeroing
        balance.pan.collect(0.437)  # a stroke's chips wait beside the emptied tray
        scale.zero(3.0)
        deadline = time.monotonic() + 3.0
        while scale.read().grams < 0.2 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert scale.stable_grams(3.0) == pytest.approx(0.437, abs=0.001)
        assert balance.pan.chips_tipped == 1


def test_a_load_that_never_settles_is_refused_as_unstable(balance):
    pan = balance.pan
    stop = threading.Event()

    def shake():  # a draught: the load changes every 50 ms
        while not stop.is_set():
            pan.place(0.01)
            time.sleep(0.05)

    shaker = threading.Thread(target=shake)
    shaker.start()
    try:
        with connect(balance.device_path) as scale:
            with pytest.raises(ScaleUnstable, match="no stable weight within 1.5 s"):
                scale.stable_grams(1.5)
            with pytest.raises(ScaleUnstable, match="could not zero"):
                scale.zero(1.0)
    finally:
        stop.set()
        shaker.join()


def test_overload_and_underload_are_refused(balance):
    with connect(balance.device_path) as scale:
        balance.pan.place(500.0)
        with pytest.raises(ScaleOverload, match="overload") as info:
            scale.stable_grams(1.0)
        assert info.value.over
        balance.pan.place(-560.0)  # the pan lifted off
        with pytest.raises(ScaleOverload, match="underload") as info:
            scale.read()
        assert not info.value.over


def test_a_heavy_tray_is_tared_when_zero_is_out_of_range(balance):
    balance.pan.place(60.0)  # beyond the 44 g zeroing range
    time.sleep(0.2)
    with connect(balance.device_path) as scale:
        scale.zero(2.0)
        assert scale.stable_grams(2.0) == pytest.approx(0.0, abs=0.002)


def test_a_silent_port_times_out_with_a_message():
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        with connect(os.ttyname(slave), reply_timeout_s=0.3) as scale:
            started = time.monotonic()
            with pytest.raises(ScaleTimeout, match="did not answer SI within 0.3 s"):
                scale.read()
            assert time.monotonic() - started < 1.0
    finally:
        os.close(master)
        os.close(slave)


def test_a_missing_port_is_refused_naming_it():
    with pytest.raises(ScalePortError, match="/dev/ttyNOSUCHSCALE"):
        connect("/dev/ttyNOSUCHSCALE")


def test_refusals_and_garbage_from_the_balance():
    master, slave = os.openpty()
    tty.setraw(slave)
    answers = iter([b"ES\r\n", b"S S 1.0 lb\r\n", b"Z I\r\n"])

    def answer():
        for reply in answers:
            os.read(master, 64)
            os.write(master, reply)

    server = threading.Thread(target=answer, daemon=True)
    server.start()
    try:
        with connect(os.ttyname(slave)) as scale:
            with pytest.raises(ScaleRefused, match="ES: syntax error"):
                scale.read()
            with pytest.raises(ScaleProtocolError, match="'lb'"):
                scale.read()
            with pytest.raises(ScaleUnstable):
                scale.zero(0.1)
    finally:
        server.join(1.0)
        os.close(master)
        os.close(slave)


def test_continuous_output_stability_is_judged_from_a_window():
    master, slave = os.openpty()
    tty.setraw(slave)
    stop = threading.Event()
    load = {"g": 12.5}

    def stream():
        while not stop.is_set():
            os.write(master, f"+ {load['g']:10.3f} g\r\n".encode())
            time.sleep(0.02)

    streamer = threading.Thread(target=stream, daemon=True)
    streamer.start()
    try:
        with connect(os.ttyname(slave), protocol="continuous", stable_window_s=0.3, stable_band_g=0.005) as scale:
            scale.zero(2.0)
            assert scale.offset_g == pytest.approx(12.5)
            load["g"] = 12.5 + 0.62
            assert scale.stable_grams(2.0) == pytest.approx(0.62, abs=0.001)

            def wobble():
                for i in range(60):
                    load["g"] = 13.0 + (0.05 if i % 2 else 0.0)
                    time.sleep(0.02)

            threading.Thread(target=wobble, daemon=True).start()
            with pytest.raises(ScaleUnstable):
                scale.stable_grams(0.8)
    finally:
        stop.set()
        streamer.join(1.0)
        os.close(master)
        os.close(slave)
