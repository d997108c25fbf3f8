"""Fixtures of the ATI tests: in-process virtual CAN buses (unique channels)."""

import uuid

import can
import pytest


@pytest.fixture
def bus_pair():
    """Two virtual buses on one fresh channel: (host side, device side)."""
    channel = f"ati-test-{uuid.uuid4().hex}"
    host = can.Bus(interface="virtual", channel=channel)
    device = can.Bus(interface="virtual", channel=channel)
    yield host, device
    host.shutdown()
    device.shutdown()
