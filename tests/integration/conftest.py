"""Fixtures of the end-to-end robot path tests (see robot_rig.py)."""

import pytest

from tests.support.robot_rig import Rig, lenient_quality


@pytest.fixture(scope="module")
def lockstep_rig():
    """One lockstep rig (F/T sensor included) shared by a module's tests."""
    rig = Rig(lockstep=True, quality=lenient_quality())
    yield rig
    rig.close()


@pytest.fixture(scope="module")
def realtime_rig():
    """One real-time rig (F/T sensor included) shared by a module's tests."""
    rig = Rig(lockstep=False, quality=lenient_quality())
    yield rig
    rig.close()
