"""Evaluation-stage scenario features used by the control designs: disturbance scenarios with
the open-loop-relative regulation score, the input-constraint flag and MPC event counts."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from aurora_flow.algorithms.metrics import j_track
from aurora_flow.spec import EvaluationSpec, ScenarioSpec
from aurora_flow.stages import evaluation, runner
from aurora_flow.testing import tiny_dataset, tiny_rom, tiny_system
from aurora_flow_plugins.controllers.linear_mpc import LinearMPCParams, LinearMPCPlugin
from aurora_flow_plugins.controllers.lqr import LQR, LQRParams


def _config(**scenario):
    spec = EvaluationSpec(duration=6.0, reference={"kind": "step", "amplitude": 0.0},
                          scenarios=[ScenarioSpec(name="s", **scenario)])
    cfg = spec.model_dump(mode="json", exclude={"scenarios", "plot"})
    cfg["scenario"] = spec.scenarios[0].model_dump(mode="json")
    return cfg


def _inputs(controller_plugin, params):
    system = tiny_system()
    data = tiny_dataset(system)
    rom = tiny_rom(system, data)
    return {"system": system, "control": controller_plugin.design(rom, data, system.metadata, params)}


def test_disturbance_signal_kinds():
    t = np.arange(100) * 0.1
    rng = np.random.default_rng(0)
    w = runner.disturbance_signal({"kind": "noise", "amplitude": 0.5, "start": 1.0, "period": 0.5},
                                      t, np.array([2.0, 4.0]), rng)
    assert w.shape == (100, 2) and np.all(w[t < 1.0] == 0)
    assert np.all(w[10:15] == w[10])  # held 5 samples
    step = runner.disturbance_signal({"kind": "step", "amplitude": 1.0, "start": 0.0}, t, np.array([3.0]), rng)
    np.testing.assert_array_equal(step, 3.0)


def test_regulation_scored_against_open_loop():
    dist = {"kind": "noise", "amplitude": 0.5, "period": 0.1}
    inputs = _inputs(LQR(), LQRParams(rho=1e-3, integral=False))
    out = evaluation.run(_config(disturbance=dist), inputs).report
    assert out["j_track_kind"] == "relative_to_open_loop"
    assert out["disturbance"]["kind"] == "noise" and out["disturbance"]["amplitude"] == 0.5  # the report says which
    assert out["stable"] and 0.0 < out["j_track"] < 100.0  # feedback beats no control
    weak = evaluation.run(_config(disturbance=dist), _inputs(LQR(), LQRParams(rho=1e6, integral=False))).report
    assert out["j_track"] < weak["j_track"] <= 100.5  # barely any control ≈ open loop
    assert not out["input_constraint_violation"]


def test_mpc_reports_events_and_no_input_violation():
    inputs = _inputs(LinearMPCPlugin(), LinearMPCParams(horizon=10))
    out = evaluation.run(_config(disturbance={"kind": "step", "amplitude": 0.8}), inputs).report
    assert out["controller_events"] == {} or out["controller_events"].get("fallback", 0) == 0
    assert not out["input_constraint_violation"]


def _j_track_after(t, Y, Y_ref, t0):
    """Eq. (jtrack) computed here by hand: trapezoids on a fine linear interpolation of the
    samples, from t0 to the end."""
    grid = np.linspace(t0, t[-1], 20001)
    E = np.column_stack([np.interp(grid, t, Y[:, i] - Y_ref[:, i]) for i in range(Y.shape[1])])
    R = np.column_stack([np.interp(grid, t, Y_ref[:, i]) for i in range(Y.shape[1])])
    return 100.0 * math.sqrt(np.trapezoid(np.sum(E**2, axis=1), grid) / np.trapezoid(np.sum(R**2, axis=1), grid))


def test_j_track_is_scored_after_two_closed_loop_time_constants():
    """T_trans = start + 2 τ_dom (τ_dom: slowest time constant of the ROM closed loop, its
    discrete eigenvalues λ mapped to −ln|λ|/T_s), capped at half the horizon; J_track integrates
    from T_trans only. Both come out of the stage equal to an independent computation, and the
    step transient it leaves out is large enough to matter."""
    spec = EvaluationSpec(duration=12.0, reference={"kind": "step", "amplitude": 0.5, "start": 1.0},
                          scenarios=[ScenarioSpec(name="s")])
    cfg = spec.model_dump(mode="json", exclude={"scenarios", "plot"}) | {
        "scenario": spec.scenarios[0].model_dump(mode="json")}
    inputs = _inputs(LQR(), LQRParams(rho=1.0, integral=True))
    out = evaluation.run(cfg, inputs)
    controller = inputs["control"]
    lam = np.abs(np.linalg.eigvals(controller.closed_loop_matrix()))
    tau = max(-controller.sample_time / math.log(v) for v in lam if 0.0 < v < 1.0)
    t_trans = min(1.0 + 2.0 * tau, 6.0)
    assert 1.0 < t_trans < 6.0  # the cap does not decide this case
    assert out.report["t_trans"] == pytest.approx(t_trans, rel=1e-9)
    a = out.artifact
    np.testing.assert_allclose(np.diff(a.t), controller.sample_time)  # not subsampled: the samples scored
    assert out.report["j_track"] == pytest.approx(_j_track_after(a.t, a.Y, a.Y_ref, t_trans), rel=1e-3)
    with_transient = _j_track_after(a.t, a.Y, a.Y_ref, 1.0)
    assert with_transient > 1.5 * out.report["j_track"]


def test_the_recording_wrapper_passes_state_and_time_through():
    """The evaluation's input recorder wraps the policy: a reset on a known state and each step's
    state and time reach the policy unchanged (an oracle-state design starts from Ψᵀx₀, a
    time-scheduled one reads t), and the commanded input comes back as floats."""
    seen = []

    class Policy:
        def reset(self, y0, x0=None):
            seen.append(("reset", y0, x0))

        def step(self, y, y_ref, x=None, *, t=0.0):
            seen.append(("step", x, t))
            return [1]

    x0, y0 = np.arange(3.0), np.ones(1)
    recorder = evaluation._Recording(Policy(), None, None)
    recorder.reset(y0, x0)
    u = recorder.step(y0, y0, x0, t=2.5)
    assert seen[0][0] == "reset" and seen[0][1] is y0 and seen[0][2] is x0
    assert seen[1][0] == "step" and seen[1][1] is x0 and seen[1][2] == 2.5
    assert u.dtype == float and u.tolist() == [1.0]


def test_the_recorder_measures_how_far_a_command_left_the_box():
    """The flag's measure: the largest excursion of a commanded input beyond [u_min, u_max], as
    a fraction of the box's width, over the run (what the policy asked for, not what the
    clipped loop applied)."""
    class Policy:
        def __init__(self, commands):
            self.commands = iter(commands)

        def step(self, y, y_ref, x=None, *, t=0.0):
            return next(self.commands)

    lo, hi = np.array([-0.25, 0.0]), np.array([0.25, 4.0])  # widths 0.5 and 4
    recorder = evaluation._Recording(Policy([[0.1, 2.0], [0.375, 2.0], [0.0, -2.0], [0.0, 4.0]]), lo, hi)
    excess = []
    for _ in range(4):
        recorder.step(np.zeros(1), np.zeros(1))
        excess.append(recorder.excess)
    # 0.125 above a width of 0.5, then 2 below a width of 4; the maximum is kept
    assert excess == [0.0, pytest.approx(0.25), pytest.approx(0.5), pytest.approx(0.5)]
    inside = evaluation._Recording(Policy([[0.25, 0.0]]), lo, hi)
    inside.step(np.zeros(1), np.zeros(1))
    assert inside.excess <= 0.0


def test_an_lqr_designed_without_the_plants_limits_is_flagged_for_commanding_beyond_them():
    """A controller designed on metadata without input limits does not clip; on the plant, whose
    actuators have them, its strong step response asks for more than the box, and the flag says so."""
    system = tiny_system()
    data = tiny_dataset(system)
    rom = tiny_rom(system, data)
    unlimited = dataclasses.replace(system.metadata, input_limits=None)
    control = LQR().design(rom, data, unlimited, LQRParams(rho=1e-4, integral=False))
    cfg = _config() | {"reference": EvaluationSpec(reference={"kind": "step", "amplitude": 1.0}).reference.model_dump(mode="json")}
    out = evaluation.run(cfg, {"system": system, "control": control}).report
    assert out["input_constraint_violation"]
    # an asymmetric box (|u_min| ≠ u_max), so each side's test is checked on its own
    lopsided = dataclasses.replace(system, metadata=dataclasses.replace(
        system.metadata, input_limits=tuple((0.5 * lo, hi) for lo, hi in system.metadata.input_limits)))
    clipped = LQR().design(rom, data, lopsided.metadata, LQRParams(rho=1e-4, integral=False))
    system = lopsided
    stage = evaluation.run(cfg, {"system": system, "control": clipped})
    assert not stage.report["input_constraint_violation"]
    # saturation_fraction: the share of samples with an input at a limit, from the applied inputs
    lo, hi = system.metadata.input_bounds()
    down = cfg | {"reference": EvaluationSpec(reference={"kind": "step", "amplitude": -1.0}).reference.model_dump(mode="json")}
    for stage, bound in ((stage, hi), (evaluation.run(down, {"system": system, "control": clipped}), lo)):
        a, U = stage.artifact, stage.artifact.U
        assert a.t.size == round(cfg["duration"] / system.metadata.sample_time) + 1  # not subsampled
        assert (a.name, a.j_track, a.stable, U.shape) == ("s", stage.report["j_track"], True, (a.t.size, system.m))
        at_limit = np.mean(np.any(np.abs(U - bound) < 1e-12, axis=1))  # up: the upper limit; down: the lower
        assert 0.0 < at_limit < 1.0 and stage.report["saturation_fraction"] == pytest.approx(at_limit)


def test_the_evaluation_default_disturbance_applies_and_a_tracking_scenario_with_it_stays_tracking():
    """``evaluation.disturbance`` is every scenario's default (reported with the scenario), and a
    disturbance alone does not make a scenario a regulation one: with a nonzero reference the
    score is the paper's J_track."""
    dist = {"kind": "noise", "amplitude": 0.5, "period": 0.1}
    inputs = _inputs(LQR(), LQRParams(rho=1e-3, integral=False))
    spec = EvaluationSpec(duration=6.0, reference={"kind": "step", "amplitude": 0.0}, disturbance=dist,
                          scenarios=[ScenarioSpec(name="s")])
    cfg = spec.model_dump(mode="json", exclude={"scenarios", "plot"}) | {"scenario": spec.scenarios[0].model_dump(mode="json")}
    out = evaluation.run(cfg, inputs).report
    assert out["disturbance"]["kind"] == "noise" and out["j_track_kind"] == "relative_to_open_loop"
    step = EvaluationSpec(reference={"kind": "step", "amplitude": 1.0}).reference.model_dump(mode="json")
    tracking = evaluation.run(cfg | {"reference": step}, inputs).report
    assert tracking["disturbance"]["kind"] == "noise" and tracking["j_track_kind"] == "paper"


def test_the_saturation_fraction_counts_only_samples_at_a_limit_and_is_zero_without_limits():
    """saturation_fraction is the share of samples with some input *at* a limit: on a box narrower
    than 1, inputs inside it but near a limit do not count; a plant without input limits reports 0."""
    system = tiny_system()
    data = tiny_dataset(system)
    rom = tiny_rom(system, data)
    narrow = dataclasses.replace(system, metadata=dataclasses.replace(
        system.metadata, input_limits=((-0.3, 0.3), (-0.3, 0.3))))
    control = LQR().design(rom, data, narrow.metadata, LQRParams(rho=1e-3, integral=True))
    step = EvaluationSpec(reference={"kind": "step", "amplitude": 0.2}).reference.model_dump(mode="json")
    stage = evaluation.run(_config() | {"reference": step}, {"system": narrow, "control": control})
    U = stage.artifact.U
    at_limit = np.mean(np.any(np.abs(np.abs(U) - 0.3) < 1e-12, axis=1))
    inside = np.mean(np.all(np.abs(U) < 0.3 - 1e-6, axis=1))
    assert 0.0 < at_limit < 1.0 and inside > 0.0  # some samples clipped, others well inside the box
    assert stage.report["saturation_fraction"] == pytest.approx(at_limit)

    free = dataclasses.replace(system, metadata=dataclasses.replace(system.metadata, input_limits=None))
    unlimited = LQR().design(rom, data, free.metadata, LQRParams(rho=1e-3, integral=True))
    report = evaluation.run(_config() | {"reference": step}, {"system": free, "control": unlimited}).report
    assert report["saturation_fraction"] == 0.0 and report["max_abs_input"] > 0.0


def test_a_long_scenario_is_subsampled_for_the_artifact_and_scored_on_every_sample():
    """The artifact keeps every ⌊n/MAX_PLOT_SAMPLES⌋-th sample for the plots (so at most about
    2·MAX_PLOT_SAMPLES of them); J_track is scored on the full run, as the recomputation shows."""
    inputs = _inputs(LQR(), LQRParams(rho=1e-3, integral=True))
    system = inputs["system"]
    Ts = inputs["control"].sample_time
    duration = 2.5 * evaluation.MAX_PLOT_SAMPLES * Ts  # 2.5 × MAX_PLOT_SAMPLES samples
    step = EvaluationSpec(reference={"kind": "step", "amplitude": 0.2}).reference.model_dump(mode="json")
    cfg = _config() | {"reference": step, "duration": duration}
    stage = evaluation.run(cfg, inputs)
    signals = runner.scenario_signals(cfg, system, Ts)
    every = signals.n_steps // evaluation.MAX_PLOT_SAMPLES
    assert every == 2
    a = stage.artifact
    assert a.t.size == -(-signals.n_steps // every)
    np.testing.assert_allclose(np.diff(a.t), every * Ts)
    full = runner.run(signals, inputs["control"].policy())
    np.testing.assert_allclose(a.Y, full.Y[::every])
    t0 = stage.report["t_trans"]
    assert stage.report["j_track"] == j_track(full.t, full.Y, full.Y_ref, t_trans=t0)
    assert stage.report["j_track"] == pytest.approx(_j_track_after(full.t, full.Y, full.Y_ref, t0), rel=1e-4)
    assert stage.report["j_track"] != j_track(a.t, a.Y, a.Y_ref, t_trans=t0)  # not the plotted samples'


def test_commands_slightly_beyond_the_box_are_flagged_and_commands_inside_are_not():
    """input_constraint_violation flags any command outside the actuator box, however little: a
    controller that does not know the limits, on a box 2 % narrower than its peak command, is
    flagged; on one 2 % wider (nothing clipped, the same loop) it is not."""
    system = tiny_system()
    data = tiny_dataset(system)
    rom = tiny_rom(system, data)
    free = dataclasses.replace(system.metadata, input_limits=None)
    control = LQR().design(rom, data, free, LQRParams(rho=1e-3, integral=False))
    step = EvaluationSpec(reference={"kind": "step", "amplitude": 0.2}).reference.model_dump(mode="json")
    cfg = _config() | {"reference": step}
    peak = evaluation.run(cfg, {"system": dataclasses.replace(system, metadata=free), "control": control}
                          ).report["max_abs_input"]
    for factor, flagged in ((0.98, True), (1.02, False)):
        box = tuple((-factor * peak, factor * peak) for _ in range(system.m))
        plant = dataclasses.replace(system, metadata=dataclasses.replace(system.metadata, input_limits=box))
        assert evaluation.run(cfg, {"system": plant, "control": control}).report["input_constraint_violation"] is flagged


def test_a_diverging_scenario_scores_inf_and_reports_unstable():
    """A loop that diverges on the full model (though stable on the ROM, as under a model error)
    is scored J_track = "inf" (JSON has no infinity) and flagged unstable."""
    import copy

    inputs = _inputs(LQR(), LQRParams(rho=1e-3, integral=False))
    control = inputs["control"]
    positive = copy.copy(control)
    positive.Kx, positive.K = -20.0 * control.Kx, -20.0 * control.K  # positive feedback,
    positive.u_limits = None  # unclipped, so the inputs grow without bound
    control.policy = positive.policy  # the ROM loop (closed_loop_matrix) stays the stable design's
    step = EvaluationSpec(reference={"kind": "step", "amplitude": 0.2}).reference.model_dump(mode="json")
    free = dataclasses.replace(inputs["system"].metadata, input_limits=None)
    plant = dataclasses.replace(inputs["system"], metadata=free)
    stage = evaluation.run(_config() | {"reference": step}, {"system": plant, "control": control})
    assert stage.report["stable"] is False and stage.report["j_track"] == "inf"
    assert stage.artifact.stable is False and math.isinf(stage.artifact.j_track)


def test_controller_events_are_counted_by_kind_and_the_horizon_is_reported():
    """controller_events counts the policy's events by their ``kind`` ("event" when an event
    names none), controller_stats is the policy's ``stats()``, and the report carries the
    scenario's horizon."""
    inputs = _inputs(LQR(), LQRParams(rho=1e-3, integral=False))
    control = inputs["control"]
    design_policy = control.policy

    class Eventful:
        """The design's policy, logging an event of each kind at the first steps."""

        def __init__(self) -> None:
            self.inner, self.events = design_policy(), []

        def reset(self, y0, x0=None):
            self.inner.reset(y0, x0)

        @property
        def state_estimate(self):
            return self.inner.state_estimate

        def step(self, y, y_ref, x=None, *, t=0.0):
            kinds = [{"kind": "fallback"}, {"kind": "fallback"}, {"kind": "slow"}, {}, {}]
            if len(self.events) < len(kinds):
                self.events.append(kinds[len(self.events)])
            self.steps = getattr(self, "steps", 0) + 1
            return self.inner.step(y, y_ref, x, t=t)

        def stats(self):
            return {"solves": self.steps}

    control.policy = Eventful
    step = EvaluationSpec(reference={"kind": "step", "amplitude": 0.2}).reference.model_dump(mode="json")
    report = evaluation.run(_config() | {"reference": step}, inputs).report
    assert report["controller_events"] == {"fallback": 2, "slow": 1, "event": 2}
    assert report["controller_stats"] == {"solves": round(6.0 / control.sample_time) + 1}  # the policy's stats()
    assert report["duration"] == pytest.approx(6.0)
