import pytest

from appliance.store import SessionStore
from appliance.trials.planing_session import SessionSettings
from appliance.trials.stroke_runner import simulated_demonstration

SMALL = SessionSettings(strokes_ip=4, strokes_exp=3, strokes_up=3, seed=5)


@pytest.fixture
def store(tmp_path):
    with SessionStore(tmp_path / "data") as s:
        yield s


@pytest.fixture(scope="session")
def demo_b():
    return simulated_demonstration("B", seed=1)
