"""Teaching the board's corners at the command line (appliance/commands/improve.py): when the
link has left teach mode on its own (a lost link, implausible measurements), the operator is
told and teach mode comes back only on their Enter."""
import io
from types import SimpleNamespace

import pytest

from appliance.commands.improve import _back_to_teach
from appliance.errors import UserError
from drivers.types import LinkMode


class _App:
    def __init__(self, mode: LinkMode):
        self.mode = mode
        self.modes_set = []
        self.client = SimpleNamespace(status=lambda: SimpleNamespace(mode=self.mode))

    def set_mode(self, mode: str) -> None:
        self.modes_set.append(mode)
        self.mode = LinkMode.TEACH

    def wait_connected(self) -> None:
        pass


def test_in_teach_mode_nothing_is_asked(monkeypatch, capsys):
    monkeypatch.setattr("sys.stdin", io.StringIO(""))
    app = _App(LinkMode.TEACH)
    _back_to_teach(app)
    assert app.modes_set == [] and capsys.readouterr().err == ""


def test_an_arm_the_link_made_hold_goes_back_to_teach_on_enter(monkeypatch, capsys):
    monkeypatch.setattr("sys.stdin", io.StringIO("\n"))
    app = _App(LinkMode.HOLD)
    _back_to_teach(app)
    assert app.modes_set == ["teach"]
    assert "left teach mode and holds where it is" in capsys.readouterr().err


def test_no_enter_leaves_the_arm_holding_with_a_clear_error(monkeypatch):
    monkeypatch.setattr("sys.stdin", io.StringIO(""))
    app = _App(LinkMode.HOLD)
    with pytest.raises(UserError, match="corners were not taught"):
        _back_to_teach(app)
    assert app.modes_set == []
