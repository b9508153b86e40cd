"""``linear_mpc``: the QP solver is built once per controller instance and not pickled."""

from __future__ import annotations

import pickle

from aurora_flow.testing import tiny_dataset, tiny_rom, tiny_system
from aurora_flow_plugins.controllers.linear_mpc import LinearMPCParams, LinearMPCPlugin


def test_solver_built_once_and_policies_independent(monkeypatch):
    system = tiny_system()
    data = tiny_dataset(system)
    c = LinearMPCPlugin().design(tiny_rom(system, data), data, system.metadata, LinearMPCParams(horizon=10))
    calls = []
    original = type(c).make_solver
    monkeypatch.setattr(type(c), "make_solver", lambda self: calls.append(1) or original(self))
    p1, p2 = c.policy(), c.policy()
    assert len(calls) == 1
    p1.mpc.events.append({"kind": "fallback"})
    assert p2.events == [] and c.policy().events == []
    clone = pickle.loads(pickle.dumps(c))
    assert "_solver" not in clone.__dict__
    clone.policy()
    assert len(calls) == 2  # the copy rebuilds on first use
