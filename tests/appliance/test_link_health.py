"""The real appliance locks its link to the emulator's own socket, and its
link status (what the panel shows) counts what a stranger sent."""
import socket

import numpy as np

from appliance.service import Appliance
from drivers.fri import codec
from drivers.fri.codec import FriState


def test_the_appliance_hears_only_its_emulator_and_counts_a_stranger(tmp_path, free_ports_config):
    with Appliance(free_ports_config, tmp_path, lockstep=True) as app:
        app.set_mode("hold")
        app.wait_connected(30)
        host, port = app.emulation.fri_address
        stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        stranger.bind(("127.0.0.1", 0))
        try:
            m = codec.new_measurement()
            m["state"] = FriState.MON
            m["msr_cart_pos"] = m["cmd_cart_pos"] = app.client.status().msr_cart_pos
            for _ in range(5):
                stranger.sendto(codec.encode(m), app.link.address)
            app.client.wait_until(lambda s: s.stats["foreign_datagrams"] >= 5, 10.0, "the stranger's datagrams")
            status = app.link_status()
            assert status.foreign_datagrams == 5 and status.implausible_measurements == 0
            assert status.controller == f"{host}:{port}"
            assert status.fri_state == "CMD" and status.mode == "hold"
            stranger.settimeout(0.2)
            try:
                stranger.recvfrom(4096)
                answered = True
            except socket.timeout:
                answered = False
            assert not answered
            assert np.isfinite(status.latency_p99_us)
        finally:
            stranger.close()
