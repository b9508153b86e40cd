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
from dataclasses import dataclass
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from aurora_flow.yamlsource import Path, SourceMap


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


class DataSpec(_Model):
    excitation: PluginRef = Field(default_factory=lambda: PluginRef(plugin="auto"))
    duration: float | None = Field(default=None, gt=0.0, description="seconds; default 10 τ_dom")
    amplitude: float = Field(default=1.0, gt=0.0, description="fraction of the input limit (or absolute if none)")
    seed: int = 0
    validation_seed: int = 1
    noise_std: float = Field(default=0.0, ge=0.0, description="output noise, relative to output RMS")
    max_snapshots: int = Field(default=2000, ge=10)
    quality: DataQualitySpec = Field(default_factory=DataQualitySpec)


class ROMValidationSpec(_Model):
    """ROM Agent checks (paper Sec. 3.1; READING-NOTES 1-2)."""

    spectral_radius_max: float = Field(default=0.98, gt=0.0)
    l2_error_max: float = Field(default=0.05, gt=0.0)
    hinf_relative_max: float = Field(default=0.1, gt=0.0)
    energy_min: float = Field(default=0.99, gt=0.0, le=1.0)
    enforce: bool = False


class ROMSpec(PluginRef):
    validation: ROMValidationSpec = Field(default_factory=ROMValidationSpec)


class ControlVerificationSpec(_Model):
    """Control Agent checks (paper Sec. 3.1)."""

    spectral_radius_max: float = Field(default=0.98, gt=0.0)
    gain_margin_db_min: float = 6.0
    phase_margin_deg_min: float = 30.0
    sigma_min_min: float = 0.5
    enforce: bool = False


class ControlSpec(PluginRef):
    verification: ControlVerificationSpec = Field(default_factory=ControlVerificationSpec)


class ReferenceSpec(_Model):
    """Reference trajectory y_ref(t): a step (or square wave / sine) per output."""

    kind: Literal["step", "square", "sine"] = "step"
    amplitude: float | list[float] = 1.0
    start: float = Field(default=0.0, ge=0.0)
    period: float | None = Field(default=None, gt=0.0)


class ScenarioSpec(_Model):
    name: str = Field(min_length=1)
    perturbation: dict[str, float] = Field(default_factory=dict)
    reference: ReferenceSpec | None = None
    seed: int = 0

    @model_validator(mode="after")
    def _positive_scales(self) -> ScenarioSpec:
        for name, scale in self.perturbation.items():
            if scale <= 0:
                raise ValueError(f"perturbation scale for {name!r} must be > 0")
        return self


def _default_scenarios() -> list[ScenarioSpec]:
    return [ScenarioSpec(name="nominal")]


class EvaluationSpec(_Model):
    duration: float | None = Field(default=None, gt=0.0, description="seconds; default 12 τ_dom")
    reference: ReferenceSpec = Field(default_factory=ReferenceSpec)
    scenarios: list[ScenarioSpec] = Field(default_factory=_default_scenarios, min_length=1)
    noise_std: float = Field(default=0.0, ge=0.0, description="measurement noise, relative to max |y_ref|")
    plot: bool = True


class SupervisionSpec(_Model):
    mode: Literal["none", "gain_scheduled", "rls", "aurora"] = "none"


class CacheSpec(_Model):
    enabled: bool = True
    dir: str | None = None


class PipelineSpec(_Model):
    """A whole pipeline: system → data → rom → control → evaluation (→ supervision)."""

    name: str = Field(default="pipeline", min_length=1)
    description: str = ""
    sample_time: float | None = Field(default=None, gt=0.0, description="seconds; default from the system")
    data_dir: str | None = None
    system: SystemSpec
    data: DataSpec = Field(default_factory=DataSpec)
    rom: ROMSpec
    control: ControlSpec
    evaluation: EvaluationSpec = Field(default_factory=EvaluationSpec)
    supervision: SupervisionSpec = Field(default_factory=SupervisionSpec)
    llm: PluginRef = Field(default_factory=lambda: PluginRef(plugin="rule_based"))
    executor: PluginRef = Field(default_factory=lambda: PluginRef(plugin="serial"))
    cache: CacheSpec = Field(default_factory=CacheSpec)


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
        hint = ""
        close = difflib.get_close_matches(name, allowed, n=1)
        if close:
            hint = f"; did you mean {close[0]!r}?"
        listing = f" (allowed: {', '.join(allowed)})" if allowed else ""
        return f"unknown key {name!r}{hint}{listing}"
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
