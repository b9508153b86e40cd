"""Declarative pipeline specification (pydantic v2), independent of plugins and numerics.

A pipeline names, for each stage, a plugin and its params::

    system:     {plugin: heat2d, params: {n: 50}}
    data:       {excitation: {plugin: prbs}, duration: 40.0}
    rom:        {plugin: pod_galerkin, params: {energy: 0.995}}
    control:    {plugin: lqr, params: {rho: 1.0}}
    evaluation: {duration: 60.0, scenarios: [...]}

Plugin params are plain mappings here; :mod:`aurora_flow.pipeline` validates them against
each plugin's own ``Params`` model. Every model forbids unknown keys. Thresholds default to
the paper's values (Sections 3.1 and 4). Errors are collected as :class:`SpecIssue` values
carrying the file, line, column and dotted field path.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ByteSize, ConfigDict, Field, ValidationError, field_validator, model_validator

from aurora_flow.yamlsource import Path, SourceMap



def did_you_mean(name: str, known: Iterable[str]) -> str:
    """"; did you mean 'x'?" for the closest of ``known`` to ``name`` (difflib), or ""."""
    close = difflib.get_close_matches(name, list(known), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""

class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


class PluginRef(_Model):
    """``{plugin: NAME, params: {...}}``; ``plugin: auto`` lets the Central Agent choose."""

    plugin: str = Field(min_length=1)
    params: dict[str, Any] = Field(default_factory=dict)


class Perturbation(_Model):
    """Scale a physical parameter: θ = scale·θ₀ (e.g. ``{parameter: mass, scale: 1.2}``)."""

    parameter: str
    scale: float = Field(gt=0.0)


class SystemSpec(PluginRef):
    perturbation: Perturbation | None = None


class DataQualitySpec(_Model):
    """Data Agent thresholds (paper Sec. 3.1): SNR > 40 dB, κ < 1e3, f_s ≥ 20 f_max."""

    snr_db_min: float = 40.0
    condition_max: float = 1e3
    sampling_factor_min: float = 20.0
    enforce: bool = True


class StabilizerSpec(_Model):
    """``data.stabilizer``: run the experiments in closed loop under the system's own stabilizer
    (:meth:`~aurora_flow.contracts.NonlinearSystem.experiment_feedback`), the excitation read as
    a reference of amplitude ``reference_amplitude`` in the reference channels' units."""

    bandwidth_hz: float = Field(default=2.0, gt=0.0, description="closed-loop bandwidth of the stabilizer [Hz]")
    damping_ratio: float = Field(default=1.0, gt=0.0, description="closed-loop damping ratio ζ")
    reference_amplitude: float = Field(default=0.1, gt=0.0, description=(
        "peak of each reference channel (e.g. rad for joint references); replaces data.amplitude"))


class DataSpec(_Model):
    excitation: PluginRef = Field(default_factory=lambda: PluginRef(plugin="auto"))
    duration: float | None = Field(default=None, gt=0.0, description="seconds; default 10 τ_dom")
    amplitude: float = Field(default=1.0, gt=0.0, description="fraction of the input limit (or absolute if none)")
    stabilizer: StabilizerSpec | None = Field(default=None, description=(
        "closed-loop experiments for a model unstable about its trim (the robot arms); default open loop"))
    seed: int = 0
    validation_seed: int = 1
    validation_experiments: int = Field(default=1, ge=1, le=100, description=(
        "validation experiments (seeds validation_seed, validation_seed + 1, ...); a nonlinear ROM is "
        "validated on all of them"))
    noise_std: float = Field(default=0.0, ge=0.0, description="output noise, relative to output RMS")
    max_snapshots: Annotated[int, Field(ge=10)] | Literal["all"] = Field(default=2000, description=(
        "state snapshots kept per experiment (evenly subsampled beyond); `all` keeps every sample, "
        "as the methods that fit one-step pairs or derivatives need"))
    quality: DataQualitySpec = Field(default_factory=DataQualitySpec)


class ROMValidationSpec(_Model):
    """ROM Agent checks (paper Sec. 3.1; docs/readings.md §1-2)."""

    spectral_radius_max: float = Field(default=0.98, gt=0.0)
    l2_error_max: float = Field(default=0.05, gt=0.0)
    hinf_relative_max: float = Field(default=0.1, gt=0.0)
    energy_min: float = Field(default=0.99, gt=0.0, le=1.0)
    nrmse_max: float = Field(default=0.05, gt=0.0, description="nonlinear ROM: worst prediction NRMSE over the "
                                                                "validation experiments")
    linearization_error_max: float = Field(default=0.05, gt=0.0, description=(
        "nonlinear ROM: relative Frobenius error of its Jacobian against the projected full-order Jacobian"))
    enforce: bool = False


class ROMSpec(PluginRef):
    validation: ROMValidationSpec = Field(default_factory=ROMValidationSpec)


class ControlVerificationSpec(_Model):
    """Control Agent checks (paper Sec. 3.1)."""

    spectral_radius_max: float = Field(default=0.98, gt=0.0)
    gain_margin_db_min: float = 6.0
    phase_margin_deg_min: float = 30.0
    sigma_min_min: float = 0.5
    full_order: bool = Field(default=True, description="also check the loop closed on the full-order model")
    robustness: bool = Field(default=True, description="compute the margins (SISO) or min σ_min(I + L) (MIMO)")
    time_limit: float = Field(default=120.0, gt=0.0, description="seconds per expensive check (named failure on excess)")
    rom_loop: bool = Field(default=True, description=(
        "nonlinear ROM: simulate the design on its own ROM tracking the training run's outputs"))
    rom_loop_excursion_max: float = Field(default=10.0, gt=1.0, description=(
        "bound on that loop's largest output excursion over the reference's (a bounded loop)"))
    enforce: bool = False


class ControlSpec(PluginRef):
    verification: ControlVerificationSpec = Field(default_factory=ControlVerificationSpec)


class ReferenceSpec(_Model):
    """Reference trajectory y_ref(t): a step (or square wave / sine) per output, optionally
    faded in over ``ramp`` seconds after ``start`` (raised cosine; see
    :func:`aurora_flow.stages.runner.reference_signal`)."""

    kind: Literal["step", "square", "sine"] = "step"
    amplitude: float | list[float] = 1.0
    start: float = Field(default=0.0, ge=0.0)
    period: float | None = Field(default=None, gt=0.0)
    ramp: float | None = Field(default=None, ge=0.0, description="raised-cosine fade-in (s) after start")


class DisturbanceSpec(_Model):
    """Additive disturbance w(t) of a scenario: E ẋ = A x + B u + G w.

    ``channel: input`` enters through B (an input disturbance, e.g. a load force at the
    actuators; amplitude a fraction of the input limit); ``channel: system`` through the
    system's own G (absolute amplitude). ``kind``: step / square / sine (``period`` s) or
    ``noise``: seeded Gaussian samples held for ``period`` s (band-limited excitation).
    """

    kind: Literal["step", "square", "sine", "noise"] = "noise"
    amplitude: float | list[float] = 0.5
    channel: Literal["input", "system"] = "input"
    start: float = Field(default=0.0, ge=0.0)
    period: float | None = Field(default=None, gt=0.0)


class ScenarioSpec(_Model):
    """One evaluation scenario. ``perturbation``: θ = s·θ₀ per named parameter, from t = 0, or
    from ``at`` seconds on (a step), ramped linearly over ``ramp`` seconds when given
    (:mod:`aurora_flow.stages.changes`): ``{mass: 1.2, at: 15.0, ramp: 10.0}``."""

    name: str = Field(min_length=1)
    perturbation: dict[str, float] = Field(default_factory=dict, description=(
        "parameter scales s (θ = s·θ₀); optional `at` (s): the change arrives then; `ramp` (s): linearly over it"))
    reference: ReferenceSpec | None = None
    disturbance: DisturbanceSpec | None = None
    seed: int = 0

    @model_validator(mode="after")
    def _positive_scales(self) -> ScenarioSpec:
        p = self.perturbation
        for name, scale in p.items():
            if name == "at" and scale < 0:
                raise ValueError("perturbation.at (the time the change arrives) must be ≥ 0 s")
            if name == "ramp" and scale < 0:
                raise ValueError("perturbation.ramp (the change's duration) must be ≥ 0 s")
            if name not in ("at", "ramp") and scale <= 0:
                raise ValueError(f"perturbation scale for {name!r} must be > 0")
        if "ramp" in p and "at" not in p:
            raise ValueError("perturbation.ramp needs perturbation.at: the time the ramp starts")
        if "at" in p and len(p) == (2 if "ramp" in p else 1):
            raise ValueError("perturbation.at without a parameter scale: nothing changes")
        return self


def _default_scenarios() -> list[ScenarioSpec]:
    return [ScenarioSpec(name="nominal")]


class EvaluationSpec(_Model):
    duration: float | None = Field(default=None, gt=0.0, description="seconds; default 12 τ_dom")
    reference: ReferenceSpec = Field(default_factory=ReferenceSpec)
    disturbance: DisturbanceSpec | None = Field(default=None, description="default for scenarios without one")
    scenarios: list[ScenarioSpec] = Field(default_factory=_default_scenarios, min_length=1)
    noise_std: float = Field(default=0.0, ge=0.0, description="measurement noise, relative to max |y_ref|")
    simulator: str | None = Field(default=None, min_length=1, description=(
        "full-order simulator of the closed-loop runs: default the pipeline's `simulation`; a nonlinear "
        "system may offer others (panda, tiago: 'mujoco', the same flexible robot stepped by MuJoCo)"))
    reference_design: Literal["none", "full_order"] = Field(default="none", description=(
        "full_order: also design the same controller (plugin and params) on the full-order model and "
        "evaluate it on the same scenarios: J* (Criterion 3), reported beside J_track as j_star and j_ratio"))
    performance_limit: float = Field(default=100.0, gt=0.0, description=(
        "Criterion 2 in the verdict: the mean J_track (%) a design must stay below; 100 % is a zero "
        "output (tracking) or no control (regulation, scored relative to the open loop)"))
    plot: bool = True


class SupervisionSpec(_Model):
    """Online supervision of each evaluation scenario (paper Sec. 4.4; issue 5 baselines).

    ``mode``: ``none`` (static design), ``gain_scheduled`` (designs precomputed at
    ``gs_scales``·θ₀ of ``gs_parameter`` — the ROM re-projected, or for a nonlinear or
    data-driven ROM re-identified on the plant at θ — scheduled on the measured parameter),
    ``rls`` (RLS-A: continuous RLS of what the ROM is linear in — [A_d B_d], EDMDc's [A B], a
    Lagrangian ROM's mass and damping scales —, controller recomputed each window when the
    estimate moved), ``aurora`` (Definition-1 routing of C1/C2/C3 to enrichment / RLS /
    retuning, Theorem-1 dwell). ``thresholds`` are :class:`SupervisorThresholds` fields
    (paper defaults; validated when the run starts). ``tau``: Algorithm 1 takes τ as an input,
    either calibrated on the healthy loop or given as a specification on ē_w.
    """

    mode: Literal["none", "gain_scheduled", "rls", "aurora"] = "none"
    routing: Literal["targeted", "retrain"] = Field(default="targeted", description=(
        "AURORA: `targeted` answers each category with its own response (C1 enrichment, C2 RLS, C3 "
        "retuning); `retrain` (the paper's Ablation B, no diagnostic routing) answers every detected "
        "degradation by the whole design procedure again — data, ROM and controller on the plant as it is"))
    window: int = Field(default=50, ge=3, description="W samples per window")
    overlap: float = Field(default=0.8, ge=0.0, lt=1.0)
    stride: int | None = Field(default=None, ge=1, description="control steps per monitoring sample; default: "
                               "the window spans window_time_constants closed-loop time constants")
    window_time_constants: float = Field(default=1.0, gt=0.0, description="automatic stride: W·stride·Ts ≈ this × τ_cl")
    tau: Literal["calibrated"] | float = Field(default="calibrated", description=(
        "Algorithm 1's degradation threshold on ē_w: `calibrated` (a factor of a high quantile of the healthy "
        "windows' ē_w) or a number, a performance specification the supervisor redesigns against"))
    thresholds: dict[str, Any] = Field(default_factory=dict, description="SupervisorThresholds overrides")
    redesign_latency: int = Field(default=20, ge=0, description="steps the old controller keeps running while a redesign is computed offline")
    snapshot_noise: float = Field(default=0.0, ge=0.0, description="per-entry noise std of the state snapshots")
    rank_rtol: float = Field(default=1e-2, ge=1e-6, lt=1.0)
    rls_forgetting: float = Field(default=0.99, gt=0.0, le=1.0, description="λ_f per monitoring sample (RLS-A, updating every control step, uses λ_f^(1/stride): the same memory in time)")
    rls_p0: float = Field(default=100.0, gt=0.0)
    rls_rcond: float = Field(default=1e-2, ge=0.0, le=1.0, description="the RLS estimate moves from the design ROM only "
                             "in directions excited to at least this fraction of the best-excited one (0: raw estimate)")
    rls_redesign_tol: float = Field(default=0.01, gt=0.0, description="RLS-A: redesign when ‖ΔΘ‖/‖Θ‖ exceeds this")
    gs_parameter: str | None = Field(default=None, description="scheduled parameter; default: the scenario's perturbed one, else the first")
    gs_scales: list[float] = Field(default_factory=lambda: [0.8, 0.9, 1.0, 1.1, 1.2], min_length=1)
    c1_energy: float = Field(default=0.99, gt=0.0, le=1.0, description="energy of the orthogonal snapshot part added")
    c1_max_new: int | None = Field(default=None, ge=1)
    c1_snapshots: int = Field(default=100, ge=2, description="recent snapshots used for enrichment")
    c3_decrease: float = Field(default=0.7, gt=0.0, lt=1.0, description="ρ ← c3_decrease·ρ when saturation limits")
    c3_increase: float = Field(default=1.3, gt=1.0, description="ρ ← c3_increase·ρ when margins do")
    c3_max_attempts: int = Field(default=2, ge=1, description="escalate after this many retunings")
    max_responses: int | None = Field(default=None, ge=0, description=(
        "AURORA: answer at most this many diagnoses with a response (supervisory cycles) per run; later ones are "
        "recorded, not answered (reverts still act). null: no budget. `aurora compare --efficiency` caps it at k "
        "to measure J_track after k cycles"))
    validate_rom: bool = Field(default=True, description=(
        "before a response with a new ROM deploys, a shadow monitor runs that ROM for one window on the live "
        "loop; it deploys only if its ROM residual ρ̄_w beats the current ROM's"))
    robust_to_current: bool = Field(default=True, description=(
        "AURORA: a response's controller deploys only if it also stabilizes the loop closed on the current ROM "
        "(the design's compensator on the ROM in force: spectral radius < 1); one that does not is rejected and "
        "asked for again at the next diagnosis"))
    degradation_margin: float | None = Field(default=1.0, ge=0.0, description=(
        "revert a deployed response whose first full window has ē_w above max((1 + margin)·ē_w before it, τ), "
        "and escalate that response's category from then on; null: keep every response"))
    monitor_start: float | None = Field(default=None, ge=0.0, description="seconds; default: after the reference transient")
    dwell: Literal["auto", "paper", "lyapunov", "none"] = Field(default="auto", description=(
        "Theorem 1's dwell between switches: paper = ln μ / ln(1/λ̄) enforced, lyapunov = the certified "
        "bound enforced, none = both recorded, every verified redesign deployed at once; auto = paper for "
        "aurora, none for the classical baselines gain_scheduled and rls (no supervisory switching)"))
    dwell_certificate: Literal["tight", "lyapunov"] = Field(default="tight", description=(
        "Theorem 1's Lyapunov matrices: tight = chosen by an SDP to minimize τ_d (falls back to lyapunov), "
        "lyapunov = those of AᵀPA − P = −I"))
    dwell_time_limit: float = Field(default=1.0, gt=0.0, description="seconds of SDP per switch (tight)")
    dwell_max_order: int = Field(default=30, ge=1, description="tight: larger ROMs use the lyapunov certificate "
                                 "(an SDP costs O(r⁶))")
    settle_time_constants: float = Field(default=6.0, gt=0.0, description="default monitor start: this many ROM "
                                         "closed-loop time constants after the reference starts (at most a quarter "
                                         "of the run), so τ is calibrated on settled windows")

    def threshold_overrides(self) -> dict[str, Any]:
        """The SupervisorThresholds overrides, a specified τ included."""
        return dict(self.thresholds) | ({} if isinstance(self.tau, str) else {"tau": float(self.tau)})

    @field_validator("tau")
    @classmethod
    def _positive_tau(cls, tau: str | float) -> str | float:
        if not isinstance(tau, str) and not tau > 0:
            raise ValueError(f"τ must be 'calibrated' or a number > 0, got {tau}")
        return tau

    @model_validator(mode="after")
    def _known_thresholds(self) -> SupervisionSpec:
        if not isinstance(self.tau, str):
            if isinstance(self.thresholds, dict) and self.thresholds.get("tau") is not None:
                raise ValueError("τ is given twice: as supervision.tau and as supervision.thresholds.tau; keep one")
        if self.thresholds:
            from aurora_flow.supervision.thresholds import SupervisorThresholds  # lazy: keeps spec light

            SupervisorThresholds.model_validate(self.thresholds)
        return self


#: the result store's size limit when a pipeline sets none (bytes)
DEFAULT_CACHE_MAX_SIZE = 4 * 1024**3


class CacheSpec(_Model):
    enabled: bool = True
    dir: str | None = None
    #: size limit of the result store ("2GiB", "500MB" or bytes); least recently used entries go first
    max_size: ByteSize = Field(default=ByteSize(DEFAULT_CACHE_MAX_SIZE), gt=0)


class CodeTaskSpec(_Model):
    """One plugin the Code Agent writes before the stages that use it (paper Sec. 3.2).

    The generated plugin is named ``name``; a pipeline slot of the same kind naming it
    (e.g. ``rom: {plugin: my_rom}``) uses the validated module. ``llm`` defaults to the
    pipeline's ``llm`` section (the backend must write code: ``litellm`` or ``replay``).
    Ablations: ``judge_revision: false`` generates once (C); ``single_agent: true`` asks one
    monolithic call to write and self-check the module, without the staged loop (A).
    """

    kind: Literal["system", "excitation", "rom_method", "controller"]
    name: str = Field(pattern=r"^[a-z][a-z0-9_]*$", description="the generated plugin's registered name")
    requirement: str = Field(min_length=1, description="what the plugin must do (natural language)")
    llm: PluginRef | None = Field(default=None, description="default: the pipeline's llm section")
    max_iterations: int = Field(default=4, ge=1, le=20)
    judge_revision: bool = True
    single_agent: bool = False
    fixture: dict[str, Any] = Field(default_factory=dict, description="judge fixture overrides")


class SandboxLimitsSpec(_Model):
    """Resource limits of each sandboxed process tree (the judge's worker and a pipeline's workers).

    CPU seconds and memory are sums over the whole tree; ``wall_seconds`` bounds one request;
    ``disk_mb`` is the size of the private tmpfs; ``output_mb`` bounds stdout plus stderr.
    """

    cpu_seconds: float = Field(default=30, gt=0)
    wall_seconds: float = Field(default=60.0, gt=0.0)
    memory_mb: int = Field(default=2048, ge=64)
    processes: int = Field(default=64, ge=1)
    disk_mb: int = Field(default=128, ge=1)
    output_mb: int = Field(default=16, ge=1)


class CodeSpec(_Model):
    """``code: {tasks: [...]}``: plugins generated, judged and cached as DAG nodes ``code[<name>]``."""

    tasks: list[CodeTaskSpec] = Field(default_factory=list)
    limits: SandboxLimitsSpec = Field(default_factory=SandboxLimitsSpec)

    @model_validator(mode="after")
    def _unique_names(self) -> CodeSpec:
        names = [t.name for t in self.tasks]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"code task names must be unique (repeated: {', '.join(duplicates)})")
        return self


class DesignLoopSpec(_Model):
    """``design_loop``: Algorithm 1's Phase-1 iterations — design, evaluate, diagnose, redesign the
    responsible node only (:mod:`aurora_flow.design_loop`). Absent: the pipeline is designed once."""

    iterations: int = Field(default=10, ge=1, le=50, description="redesigns tried at most")
    j_tolerance: float = Field(default=0.10, gt=0.0, description=(
        "with a reference design: stop once J/J* ≤ 1 + j_tolerance (Criterion 3's 1.10)"))
    order_growth: float = Field(default=1.5, gt=1.0, description="a C1 redesign sets the ROM order to ⌈growth·r⌉")
    rho_factor: float = Field(default=4.0, gt=1.0, description=(
        "a C3 redesign divides or multiplies ρ by this; after a probe that changed J by less than "
        "min_improvement the next one in the same direction squares the step (×f, f², f⁴, f⁸, f¹⁶)"))
    input_share_min: float = Field(default=1e-3, gt=0.0, lt=1.0, description=(
        "below this share of the input term in the controller's stage cost (input_cost_share) the input "
        "weight is inactive: a bolder ρ cannot change the gain, so C3 retunes go gentler"))
    min_improvement: float = Field(default=0.01, ge=0.0, lt=1.0, description=(
        "a redesign is kept when it lowers the mean J_track by at least this fraction"))


class PipelineSpec(_Model):
    """A whole pipeline: system → data → rom → control → evaluation (→ supervision)."""

    name: str = Field(default="pipeline", min_length=1)
    description: str = ""
    sample_time: float | None = Field(default=None, gt=0.0, description="seconds; default from the system")
    simulation: Literal["auto", "zoh", "crank_nicolson", "bdf2"] = Field(
        default="auto", description="full-order stepping: exact ZOH (small N) or an implicit sparse scheme; auto picks")
    data_dir: str | None = None
    system: SystemSpec
    data: DataSpec = Field(default_factory=DataSpec)
    rom: ROMSpec
    control: ControlSpec
    evaluation: EvaluationSpec = Field(default_factory=EvaluationSpec)
    supervision: SupervisionSpec = Field(default_factory=SupervisionSpec)
    code: CodeSpec = Field(default_factory=CodeSpec)
    llm: PluginRef = Field(default_factory=lambda: PluginRef(plugin="rule_based"))
    executor: PluginRef = Field(default_factory=lambda: PluginRef(plugin="serial"))
    cache: CacheSpec = Field(default_factory=CacheSpec)
    design_loop: DesignLoopSpec | None = None


# --------------------------------------------------------------------------- errors


@dataclass(frozen=True)
class SpecIssue:
    """One problem in a pipeline file: where, which field, what."""

    filename: str
    line: int
    column: int
    path: str
    message: str

    def __str__(self) -> str:
        field_part = f"{self.path}: " if self.path else ""
        return f"{self.filename}:{self.line}:{self.column}: {field_part}{self.message}"


class SpecError(ValueError):
    """Invalid pipeline; ``issues`` lists every problem found."""

    def __init__(self, issues: list[SpecIssue]) -> None:
        self.issues = issues
        super().__init__("\n".join(str(i) for i in issues))


def dotted(path: Path) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def issues_from_validation(
    exc: ValidationError, model: type[BaseModel], source: SourceMap, prefix: Path = ()
) -> list[SpecIssue]:
    """Translate pydantic errors into located, human messages."""
    issues = []
    for err in exc.errors(include_url=False):
        loc = tuple(part for part in err["loc"] if not (isinstance(part, str) and part.startswith("function-")))
        path = prefix + loc
        is_key = err["type"] == "extra_forbidden"
        line, col = source.locate(path, key=is_key)
        issues.append(SpecIssue(source.filename, line, col, dotted(path), _message(err, model, loc)))
    return issues


def _message(err: dict[str, Any], model: type[BaseModel], loc: Path) -> str:
    kind, ctx = err["type"], err.get("ctx", {})
    bounds = {
        "greater_than_equal": ("≥", "ge"),
        "greater_than": (">", "gt"),
        "less_than_equal": ("≤", "le"),
        "less_than": ("<", "lt"),
    }
    if kind in bounds:
        symbol, key = bounds[kind]
        return f"must be {symbol} {ctx.get(key)} (got {err.get('input')!r})"
    if kind == "missing":
        return "required field is missing"
    if kind == "extra_forbidden":
        allowed = _fields_at(model, loc[:-1])
        name = str(loc[-1]) if loc else ""
        listing = f" (allowed: {', '.join(allowed)})" if allowed else ""
        return f"unknown key {name!r}{did_you_mean(name, allowed)}{listing}"
    if kind == "literal_error":
        return f"must be one of {ctx.get('expected')} (got {err.get('input')!r})"
    if kind.endswith("_type") or kind.endswith("_parsing"):
        expected = kind.split("_")[0]
        names = {"int": "an integer", "float": "a number", "bool": "true or false", "string": "a string",
                 "dict": "a mapping", "list": "a list", "model": "a mapping"}
        return f"expected {names.get(expected, expected)}, got {err.get('input')!r}"
    return str(err.get("msg", "invalid value"))


def _fields_at(model: type[BaseModel], loc: Path) -> list[str]:
    """Field names of the (sub)model reached by ``loc`` (best effort, for did-you-mean hints)."""
    current: Any = model
    for part in loc:
        if isinstance(part, int):
            continue
        if not (isinstance(current, type) and issubclass(current, BaseModel)) or part not in current.model_fields:
            return []
        current = _submodel(current.model_fields[part].annotation)
    if isinstance(current, type) and issubclass(current, BaseModel):
        return sorted(current.model_fields)
    return []


def _submodel(annotation: Any) -> Any:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()):
        found = _submodel(arg)
        if found is not None:
            return found
    return None
