"""The control channel's op table (sim/emulator/control_ops.py) and the documentation it produces."""
import re

import pytest

import sim.control
from sim.control import ControlRequestError
from sim.emulator.control_ops import CONTROL_OPS, OPERATOR_OPS, control_ops_doc, serve_control_request
from sim.planing_emulation import PLANING_OPS


def test_the_control_channel_documents_exactly_the_ops_the_table_serves():
    assert control_ops_doc() in sim.control.__doc__
    listed = re.findall(r"^    [* ] (\w+)  ", sim.control.__doc__, flags=re.MULTILINE)
    assert listed == list(CONTROL_OPS)
    assert set(PLANING_OPS) <= set(CONTROL_OPS)
    assert all(op.doc and "\n" not in op.doc for op in CONTROL_OPS.values())


def test_the_operator_port_serves_the_hands_only():
    assert OPERATOR_OPS == ("ping", "push", "clear_push", "hand_set", "hand_programme", "hand_state")


class _StandIn:
    """Just what the two refusals look at."""

    def __init__(self, operator_only: bool):
        self.operator_only = operator_only


def test_an_unknown_op_is_refused_naming_every_op():
    with pytest.raises(ControlRequestError, match="unknown op 'warp'; known: ping, push, .*, board_save, task_begin, task_end, task_state$"):
        serve_control_request(_StandIn(False), {"op": "warp"})


def test_the_operator_port_refuses_the_other_ops():
    with pytest.raises(ControlRequestError, match="the operator's hands do ping, push, .* only, not 'truth'"):
        serve_control_request(_StandIn(True), {"op": "truth"})
