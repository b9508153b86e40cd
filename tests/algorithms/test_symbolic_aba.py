"""Tests of aurora_flow.algorithms.robots.symbolic: CasADi ABA and RNEA against Pinocchio on the
locked rigid Panda, the 21-DOF flexible Panda and the 25-DOF TIAGo (values, exact Jacobians
against computeABADerivatives), a synthetic tree of every supported joint type with armature,
refused joint types, pickling."""

from __future__ import annotations

import pickle
from functools import cache

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")
ca = pytest.importorskip("casadi")

from aurora_flow.algorithms.robots.symbolic import casadi_aba, casadi_rnea  # noqa: E402

SAMPLES = 20
VALUE_RTOL, JACOBIAN_RTOL = 1e-12, 1e-9
FLOOR = 1e-12  # absolute floor of the relative-error scale


def relative_error(ours: np.ndarray, ref: np.ndarray) -> float:
    return float(np.abs(np.asarray(ours) - ref).max() / max(float(np.abs(ref).max()), FLOOR))


@cache
def panda_models() -> tuple[pin.Model, pin.Model]:
    """(locked rigid Panda, flexible Panda): the ROM's 7-DOF model with the bending joints
    locked at their trim, and the 21-DOF plant model it was reduced from."""
    from aurora_flow_plugins.rom_methods.second_order_galerkin import (
        SecondOrderGalerkin,
        SecondOrderGalerkinParams,
    )
    from aurora_flow_plugins.systems.panda import Panda

    system = Panda().build(Panda().Params(sample_time=0.005, substeps=25))
    rom = SecondOrderGalerkin().reduce(system, None, SecondOrderGalerkinParams(elastic_modes=0, integrator="heun"), 0.005)
    return rom.galerkin.locked, system.dynamics.model


@cache
def tiago_model() -> pin.Model:
    from aurora_flow_plugins.systems.tiago import Tiago

    return Tiago().build(Tiago().Params()).dynamics.model


@cache
def synthetic_model() -> pin.Model:
    """A branching tree of every supported joint type, random placements and inertias, and
    nonzero armature (which pinocchio.aba adds to the joint-space inertia)."""
    rng = np.random.default_rng(7)
    pin.seed(7)

    def unit(x: list[float]) -> np.ndarray:
        return np.asarray(x, dtype=float) / np.linalg.norm(x)

    # (parent, joint) in depth-first order, every subtree contiguous, as Pinocchio's CRBA and
    # derivative algorithms require (ABA and RNEA do not)
    joints = [(0, pin.JointModelRZ()), (1, pin.JointModelRevoluteUnaligned(unit([0.3, -0.5, 0.8]))),
              (2, pin.JointModelPY()), (3, pin.JointModelPX()), (1, pin.JointModelRX()),
              (5, pin.JointModelPrismaticUnaligned(unit([1.0, 2.0, -0.5]))), (6, pin.JointModelRY()),
              (0, pin.JointModelPZ())]
    model = pin.Model()
    for k, (parent, joint) in enumerate(joints):
        jid = model.addJoint(parent, joint, pin.SE3.Random(), f"j{k}")
        model.appendBodyToJoint(jid, pin.Inertia.Random(), pin.SE3.Identity())
    model.armature = rng.uniform(0.05, 0.5, model.nv)
    return model


MODELS = {
    "panda_locked": lambda: panda_models()[0],
    "panda_flexible": lambda: panda_models()[1],
    "tiago": tiago_model,
    "synthetic": synthetic_model,
}


@cache
def functions(name: str) -> tuple[ca.Function, ca.Function, ca.Function]:
    """(ABA, RNEA, [∂q̈/∂q, ∂q̈/∂v, ∂q̈/∂τ]) of model ``name``, built once."""
    model = MODELS[name]()
    aba, rnea = casadi_aba(model), casadi_rnea(model)
    q, v, tau = (ca.SX.sym(s, model.nv) for s in ("q", "v", "tau"))
    qdd = aba(q, v, tau)
    jac = ca.Function("aba_jac", [q, v, tau], [ca.jacobian(qdd, q), ca.jacobian(qdd, v), ca.jacobian(qdd, tau)])
    return aba, rnea, jac


def samples(model: pin.Model, seed: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-np.pi, np.pi, model.nq), rng.standard_normal(model.nv), 10.0 * rng.standard_normal(model.nv))
            for _ in range(SAMPLES)]


@pytest.mark.parametrize("name", list(MODELS))
def test_aba_matches_pinocchio(name: str) -> None:
    model = MODELS[name]()
    aba = functions(name)[0]
    data = model.createData()
    assert aba.name() == "aba" and aba.name_in() == ["q", "v", "tau"] and aba.name_out() == ["qdd"]
    assert aba.size_in(0) == (model.nq, 1) and aba.size_out(0) == (model.nv, 1)
    worst = max(relative_error(aba(q, v, tau).full().ravel(), pin.aba(model, data, q, v, tau))
                for q, v, tau in samples(model, 1))
    assert worst <= VALUE_RTOL, worst


@pytest.mark.parametrize("name", list(MODELS))
def test_rnea_matches_pinocchio(name: str) -> None:
    model = MODELS[name]()
    rnea = functions(name)[1]
    data = model.createData()
    assert rnea.name() == "rnea" and rnea.size_out(0) == (model.nv, 1)
    worst = max(relative_error(rnea(q, v, a).full().ravel(), pin.rnea(model, data, q, v, a))
                for q, v, a in samples(model, 2))
    assert worst <= VALUE_RTOL, worst


@pytest.mark.parametrize("name", list(MODELS))
def test_jacobians_match_aba_derivatives(name: str) -> None:
    model = MODELS[name]()
    jac = functions(name)[2]
    data = model.createData()
    worst = np.zeros(3)
    for q, v, tau in samples(model, 3):
        pin.computeABADerivatives(model, data, q, v, tau)
        Minv = np.triu(data.Minv) + np.triu(data.Minv, 1).T  # only the upper triangle is guaranteed
        for k, (ours, ref) in enumerate(zip(jac(q, v, tau), (data.ddq_dq, data.ddq_dv, Minv))):
            worst[k] = max(worst[k], relative_error(ours.full(), ref))
    assert np.all(worst <= JACOBIAN_RTOL), worst


def test_mx_equals_sx() -> None:
    model = synthetic_model()
    aba_sx, rnea_sx, _ = functions("synthetic")
    aba_mx, rnea_mx = casadi_aba(model, "MX"), casadi_rnea(model, "MX")
    assert aba_mx.is_a("MXFunction") and aba_sx.is_a("SXFunction")
    for q, v, tau in samples(model, 4)[:5]:
        assert relative_error(aba_mx(q, v, tau).full(), aba_sx(q, v, tau).full()) <= 1e-13
        assert relative_error(rnea_mx(q, v, tau).full(), rnea_sx(q, v, tau).full()) <= 1e-13


def test_rnea_inverts_aba_with_armature() -> None:
    """τ = RNEA(q, v, ABA(q, v, τ)), armature included on both sides."""
    model = synthetic_model()
    aba, rnea, _ = functions("synthetic")
    assert np.all(model.armature > 0.0)
    for q, v, tau in samples(model, 5)[:5]:
        assert relative_error(rnea(q, v, aba(q, v, tau)).full().ravel(), tau) <= 1e-12


@pytest.mark.parametrize("joint", [pin.JointModelSpherical, pin.JointModelFreeFlyer, pin.JointModelRUBZ],
                         ids=lambda j: j.__name__)
def test_unsupported_joint_is_refused(joint: type) -> None:
    model = pin.Model()
    jid = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "hinge")
    model.appendBodyToJoint(jid, pin.Inertia.Random(), pin.SE3.Identity())
    jid = model.addJoint(jid, joint(), pin.SE3.Random(), "odd")
    model.appendBodyToJoint(jid, pin.Inertia.Random(), pin.SE3.Identity())
    shortname = model.joints[jid].shortname()
    for build in (casadi_aba, casadi_rnea):
        with pytest.raises(ValueError, match=shortname):
            build(model)


def test_unknown_symbol_type_is_refused() -> None:
    with pytest.raises(ValueError, match="symbol"):
        casadi_aba(synthetic_model(), symbol="DM")


def test_function_pickles() -> None:
    model = panda_models()[0]
    aba = functions("panda_locked")[0]
    restored = pickle.loads(pickle.dumps(aba))
    assert restored.name() == "aba" and restored.n_instructions() == aba.n_instructions()
    for q, v, tau in samples(model, 6)[:3]:
        assert np.array_equal(restored(q, v, tau).full(), aba(q, v, tau).full())
