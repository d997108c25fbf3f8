"""The panel calls the appliance only through appliance.api.ApplianceApi (and the improvement
session's protocol): the real Appliance and the test double must both offer every method with
parameters the panel can pass. A change of a signature that would break the panel fails here
(and in the browser tests against the real appliance, tests/ui/test_browser_jobs.py)."""
import inspect

import pytest


from tests.support.fake_appliance import FakeAppliance, FakeImprovementSession

from appliance.api import ApplianceApi, ImprovementApi, ImprovementSession
from appliance.improvement import PanelSession
from appliance.service import Appliance


def protocol_methods(protocol) -> dict:
    return {name: member for name, member in vars(protocol).items()
            if callable(member) and not name.startswith("_")}


def accepts(implementation, declared) -> list[str]:
    """What is wrong with ``implementation`` as an implementation of ``declared`` (empty: nothing)."""
    problems = []
    want = list(inspect.signature(declared).parameters.values())[1:]  # without self
    have = inspect.signature(implementation).parameters
    have_list = [p for p in have.values() if p.name != "self"]
    for index, p in enumerate(want):
        q = have.get(p.name)
        if q is None:
            if not any(x.kind == inspect.Parameter.VAR_KEYWORD for x in have_list) or \
                    p.kind != inspect.Parameter.KEYWORD_ONLY:
                problems.append(f"no parameter {p.name!r}")
            continue
        if p.kind in (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD):
            if have_list.index(q) != index or q.kind == inspect.Parameter.KEYWORD_ONLY:
                problems.append(f"{p.name!r} is not positional parameter {index + 1}")
        if p.default is not inspect.Parameter.empty and q.default is inspect.Parameter.empty \
                and q.kind not in (inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD):
            problems.append(f"{p.name!r} has no default (the panel may leave it out)")
    declared_names = {p.name for p in want}
    for q in have_list:
        if q.name not in declared_names and q.default is inspect.Parameter.empty \
                and q.kind not in (inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD):
            problems.append(f"extra required parameter {q.name!r}")
    return problems


CASES = [(ApplianceApi, Appliance), (ApplianceApi, FakeAppliance), (ImprovementApi, Appliance),
         (ImprovementApi, FakeAppliance), (ImprovementSession, PanelSession),
         (ImprovementSession, FakeImprovementSession)]


@pytest.mark.parametrize("protocol, implementation", CASES, ids=lambda c: c.__name__)
def test_every_method_the_panel_calls_exists_with_compatible_parameters(protocol, implementation):
    problems = {}
    for name, declared in protocol_methods(protocol).items():
        method = getattr(implementation, name, None)
        if method is None:
            problems[name] = ["missing"]
            continue
        wrong = accepts(method, declared)
        if wrong:
            problems[name] = wrong
    assert not problems, f"{implementation.__name__} does not implement {protocol.__name__}: {problems}"


def test_the_check_itself_catches_a_changed_signature():
    class Declared:
        def export(self, fmt: str, out_dir: str, episode_ids, progress=None) -> str: ...

    class Renamed:
        def export(self, format: str, out_dir: str, episode_ids, progress=None) -> str: ...

    class Reordered:
        def export(self, out_dir: str, fmt: str, episode_ids, progress=None) -> str: ...

    class NoDefault:
        def export(self, fmt: str, out_dir: str, episode_ids, progress) -> str: ...

    class ExtraRequired:
        def export(self, fmt: str, out_dir: str, episode_ids, progress=None, *, user) -> str: ...

    class Fine:
        def export(self, fmt: str, out_dir: str, episode_ids, progress=None, *, fps: int = 0) -> str: ...

    for wrong in (Renamed, Reordered, NoDefault, ExtraRequired):
        assert accepts(wrong.export, Declared.export), wrong.__name__
    assert accepts(Fine.export, Declared.export) == []
