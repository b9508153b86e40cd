"""The Central Agent's designer: natural-language description → a valid, commented pipeline YAML.

Two questions are put to the LLM backend (paper Sec. 3.1, Central Agent), each a pydantic
model (:mod:`aurora_flow.agent_schemas`):

1. ``SystemProfile``: system type (PDE/ODE), linearity, dimension, time scales, constraints,
   objective, and which registered system plugin is meant. When the system is known it is
   built (default params) and its metadata — facts, not guesses — override the profile's numbers;
2. ``DesignChoice``: ROM method, controller and excitation among the *registered* plugins
   (the schema's enums), each with params and a rationale.

With ``single_agent=True`` (paper Ablation A) both are asked in one monolithic call. The
``rule_based`` backend answers from the facts (the Scripted Pipeline); LLM backends answer
free text. If an LLM backend is unreachable after its retries and its ``fallback`` is
``rule_based``, the decision tree answers instead and the result says so. Plugin params the
chosen plugin rejects are dropped (its defaults apply) with a note. The pipeline carries a
``design_loop`` section (Algorithm 1's Phase 1: :data:`DESIGN_ITERATIONS` diagnosed redesigns on
the full model), so ``aurora run`` of it iterates the design as the paper's agent does. The YAML
is validated with :func:`aurora_flow.pipeline.parse_pipeline` before it is returned.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from aurora_flow.agent_schemas import (
    DesignChoice,
    SystemProfile,
    design_choice_model,
    single_agent_model,
)
from aurora_flow.errors import UsageError
from aurora_flow.llm import (CallRecord, LLMCache, LLMClient, LLMInvalidReply, LLMUnavailable, Transcript, redact,
                             totals)
from aurora_flow.pipeline import Pipeline, parse_pipeline
from aurora_flow.registry import Registry, default_registry

PERTURBATION_SCALES = (0.8, 1.2)  # paper Sec. 4: ±20 % on the dominant physical parameter
#: Phase-1 redesigns of a designed pipeline (Algorithm 1; Criterion 3 reads η after 10)
DESIGN_ITERATIONS = 10
#: samples per data experiment and per evaluation scenario a designed pipeline may ask for; the
#: shipped ISS pipelines use 20,000–30,000 (10–12 τ_dom of ISS 1R would be 770,000 at 5 ms)
STEP_BUDGET = 30_000


@dataclass
class DesignResult:
    yaml_text: str
    pipeline: Pipeline
    profile: SystemProfile
    choice: DesignChoice
    backend: str
    model: str
    notes: list[str] = field(default_factory=list)
    calls: list[CallRecord] = field(default_factory=list)
    fallback: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"backend": self.backend, "model": self.model, "fallback": self.fallback,
                "profile": self.profile.model_dump(), "choice": self.choice.model_dump(), "notes": self.notes,
                "calls": [c.to_dict() for c in self.calls], "totals": totals(self.calls)}


def _system_facts(registry: Registry, name: str, data_dir: str | None,
                  params: Mapping[str, Any] | None = None) -> tuple[dict[str, Any] | None, list[str], str]:
    """(metadata dict with parameter names, parameter names, note) of a registered system at
    ``params`` (default: the plugin's defaults)."""
    plugin = registry.get("system", name)
    try:
        system = plugin.build(plugin.Params.model_validate(dict(params or {})), data_dir=data_dir)
    except Exception as exc:  # noqa: BLE001 - facts are optional; the design goes on from the text
        return None, [], f"system {name!r} could not be built for its metadata ({type(exc).__name__}: {exc})"
    meta = system.metadata.to_dict()
    names = [p.name for p in system.parameters]
    meta["parameters"] = names
    meta["dc_gain_sigma_min"], meta["dc_gain_sigma_max"] = _dc_gain_sigmas(system)
    if params:  # a user's own model: is it stable? (dense, as its time scales were)
        meta["stability"] = _stability(system)
    return meta, names, ""


def _model_facts(model: str | Path | None, meta: Mapping[str, Any]) -> str:
    """What was read from a user's model file, for the YAML header."""
    return (f"read from {model}: N = {meta['n_states']}, m = {meta['n_inputs']}, p = {meta['n_outputs']}, "
            f"τ_dom = {meta['dominant_time_constant']:.4g} s, τ_fast = {meta['fastest_time_constant']:.4g} s, "
            f"open loop {meta.get('stability', 'stability not computed')}")


def _stability(system: Any) -> str:
    """"stable" / "unstable (max Re λ = …)" of a linear system up to N = 2000, else "not computed"."""
    import numpy as np
    import scipy.linalg as sla

    def dense(M: Any) -> np.ndarray:
        return M.toarray() if hasattr(M, "toarray") else np.asarray(M, dtype=float)

    if system.n > 2000:
        return "stability not computed (N > 2000)"
    lam = sla.eigvals(dense(system.A), None if system.E is None else dense(system.E))
    growth = float(np.max(lam[np.isfinite(lam)].real))
    return "stable" if growth < 0 else f"unstable (max Re λ = {growth:.4g} s⁻¹)"


def _dc_gain_sigmas(system: Any) -> tuple[float | None, float | None]:
    """(σ_min, σ_max) of G(0) = D − C A⁻¹ B (one sparse LU solve, m right-hand sides); None if A is singular."""
    import numpy as np

    from aurora_flow.algorithms.frequency import frequency_response

    try:
        G0 = frequency_response(system.A, system.B, system.C, system.D, system.E, np.array([0.0]))[0]
        sigma = np.linalg.svd(np.atleast_2d(G0), compute_uv=False)
    except Exception:  # noqa: BLE001 - a singular A (integrator) has no finite DC gain
        return None, None
    if not sigma.size or not np.all(np.isfinite(sigma)):
        return None, None
    return float(sigma.min()), float(sigma.max())


def _context(registry: Registry) -> dict[str, Any]:
    registered = {kind: registry.names(kind) for kind in ("rom_method", "controller", "excitation")}
    preferred = {n: getattr(registry.get("rom_method", n), "preferred_excitation", None)
                 for n in registered["rom_method"]}
    fields = {n: sorted(registry.get(kind, n).Params.model_fields)
              for kind in ("rom_method", "controller", "excitation") for n in registered[kind]}
    return {"registered": registered, "preferred_excitation": preferred, "param_fields": fields}


def _profile_messages(description: str, systems: Mapping[str, str], metadata: Mapping[str, Any] | None) -> list[dict[str, str]]:
    facts = f"\nKnown facts from the built model: {json.dumps(metadata, default=str)}" if metadata else ""
    listing = "\n".join(f"- {n}: {d}" for n, d in systems.items())
    return [
        {"role": "system", "content": "You are the Central Agent of AURORA. Extract the control problem's facts: "
                                      "system type (PDE or ODE), linearity, dimension, time scales, constraints, "
                                      "objective, and which registered system is meant (or null)."},
        {"role": "user", "content": f"Problem description:\n{description}\n\nRegistered systems:\n{listing}{facts}"},
    ]


def _choice_messages(profile: SystemProfile, ctx: Mapping[str, Any]) -> list[dict[str, str]]:
    return [
        {"role": "system", "content": "You are the Central Agent of AURORA. Select the ROM method (POD-Galerkin for "
                                      "energy-dominant/PDE systems, balanced truncation for input-output problems, "
                                      "DMD for Koopman-linearizable dynamics), the controller (LQR for unconstrained "
                                      "linear, MPC for constrained or nonlinear) and the matched excitation. Give "
                                      "a rationale for each choice."},
        {"role": "user", "content": f"Profile: {profile.model_dump_json()}\nRegistered plugins: "
                                    f"{json.dumps(ctx['registered'])}\nParams each plugin accepts: "
                                    f"{json.dumps(ctx['param_fields'])}"},
    ]


def _fit_stated_facts(registry: Registry, stated: SystemProfile, metadata: dict[str, Any] | None,
                      names: list[str], data_dir: str | None) -> tuple[dict[str, Any] | None, list[str], dict[str, Any], list[str]]:
    """The user's numbers win over a system's defaults where its params can realize them
    (:meth:`~aurora_flow.contracts.SystemPlugin.params_for`): (metadata, parameter names, the
    params that realize them or {} when none do, what to say)."""
    plugin = registry.get("system", stated.system)
    facts = {k: getattr(stated, k) for k in ("n_states", "n_inputs", "n_outputs")}
    overrides = plugin.params_for(facts)
    if not overrides:
        return metadata, names, {}, []
    refit, refit_names, note = _system_facts(registry, stated.system, data_dir, overrides)
    if refit is None or _conflicts(stated, refit):
        return metadata, names, {}, [note] if note else []
    said = ", ".join(f"{k} = {v}" for k, v in overrides.items())
    return refit, refit_names, overrides, [f"the description's numbers win over {stated.system}'s defaults: {said}"]


def _conflicts(stated: SystemProfile, metadata: Mapping[str, Any] | None) -> list[str]:
    """Where the numbers the description states disagree with the chosen system's (the model's
    are used: a pipeline runs the model)."""
    if not metadata:
        return []
    return [f"you said {symbol} = {getattr(stated, key)}; {metadata.get('name')} has {symbol} = {metadata[key]} "
            "(the model's value is used)"
            for key, symbol in (("n_states", "N"), ("n_inputs", "m"), ("n_outputs", "p"))
            if getattr(stated, key) is not None and metadata.get(key) is not None and getattr(stated, key) != metadata[key]]


def _merge_facts(profile: SystemProfile, metadata: Mapping[str, Any] | None) -> SystemProfile:
    if not metadata:
        return profile
    update = {k: metadata[k] for k in ("origin", "linear", "n_states", "n_inputs", "n_outputs",
                                       "dominant_time_constant", "fastest_time_constant") if metadata.get(k) is not None}
    return profile.model_copy(update=update)


def _ask(client: LLMClient, description: str, systems: Mapping[str, str], system: str | None,
         metadata: dict[str, Any] | None, ctx: dict[str, Any], single_agent: bool,
         registry: Registry, data_dir: str | None) -> tuple[SystemProfile, DesignChoice, dict[str, Any] | None, list[str], list[str]]:
    notes: list[str] = []
    params_names: list[str] = []
    choice_model = design_choice_model(ctx["registered"]["rom_method"], ctx["registered"]["controller"],
                                       ctx["registered"]["excitation"])
    base_ctx = {"description": description, "systems": list(systems), "system": system, "metadata": metadata, **ctx}
    if single_agent:
        msgs = _profile_messages(description, systems, metadata)
        msgs[-1] = {"role": "user", "content": msgs[-1]["content"] + "\n\n" + _choice_messages(
            SystemProfile(), ctx)[1]["content"].split("\n", 1)[1] + "\nAnswer both the profile and the choice."}
        answer = client.json(msgs, single_agent_model(choice_model), purpose="design:single_agent", context=base_ctx)
        profile, choice = answer.profile, answer.choice
    else:
        profile = client.json(_profile_messages(description, systems, metadata), SystemProfile,
                              purpose="design:profile", context=base_ctx)
    if system is not None:
        profile = profile.model_copy(update={"system": system})
    if metadata is None and profile.system in systems:
        stated = profile  # read from the text alone
        metadata, params_names, note = _system_facts(registry, profile.system, data_dir)
        notes += [note] if note else []
        fitted: dict[str, Any] = {}
        conflicts = _conflicts(stated, metadata)
        if conflicts:
            metadata, params_names, fitted, said = _fit_stated_facts(registry, stated, metadata, params_names, data_dir)
            notes += said
            if not fitted and system is None:
                raise UsageError("the description's facts rule out the system it names: "
                                 + "; ".join(c.replace(" (the model's value is used)", ": not chosen") for c in conflicts)
                                 + f". Name it with --system {stated.system} to use it anyway, or give your own model "
                                   "with --own-model FILE")
            notes += [] if fitted else conflicts
        if metadata is not None and client.backend.structured_native and not single_agent:
            # the decision tree re-reads the description with the built model's facts
            base_ctx = {**base_ctx, "system": profile.system, "metadata": metadata}
            profile = client.json(_profile_messages(description, systems, metadata), SystemProfile,
                                  purpose="design:profile", context=base_ctx)
        if fitted:
            profile = profile.model_copy(update={"system_params": {**profile.system_params, **fitted}})
    elif metadata is not None:
        params_names = list(metadata.get("parameters", []))
        if client.backend.structured_native and not single_agent and system is not None:
            # a system named with --system: the text's own numbers, read without the model's, still count
            stated = client.json(_profile_messages(description, systems, None), SystemProfile,
                                 purpose="design:profile", context={**base_ctx, "metadata": None})
            stated = stated.model_copy(update={"system": system})
            if _conflicts(stated, metadata):
                metadata, params_names, fitted, said = _fit_stated_facts(registry, stated, metadata, params_names,
                                                                         data_dir)
                notes += said + ([] if fitted else _conflicts(stated, metadata))
                if fitted:
                    profile = profile.model_copy(update={"system_params": {**profile.system_params, **fitted}})
    profile = _merge_facts(profile, metadata)
    if not single_agent:
        choice = client.json(_choice_messages(profile, ctx), choice_model, purpose="design:choice",
                             context={**base_ctx, "profile": profile.model_dump()})
    return profile, choice, metadata, params_names, notes


def design(description: str, *, system: str | None = None, backend: str = "rule_based",
           llm_params: Mapping[str, Any] | None = None, single_agent: bool = False,
           cache_dir: str | Path | None = None, transcript: str | Path | None = None,
           data_dir: str | None = None, name: str | None = None, registry: Registry | None = None,
           model: str | Path | None = None, evaluation: Mapping[str, Any] | None = None) -> DesignResult:
    """Design a pipeline for ``description`` (see module docstring). ``model``: the user's own
    linear model (a ``.mat``, ``.npz`` or MatrixMarket directory) as the system, through
    ``matrix_file`` with its path; the facts read from it (N, m, p, time scales, stability)
    are the profile's and are stated in the YAML header. ``evaluation``: the evaluation section
    the design must pass (reference, scenarios, horizon), when the problem states it; the design
    follows its reference (:func:`_reference_rule`). Default: a step on every output at nominal
    and ±20 % of the system's first physical parameter, over 12 τ_dom."""
    registry = registry or default_registry()
    own: dict[str, Any] = {}
    if system == "matrix_file" and model is None:
        raise UsageError("matrix_file reads your own model: give the file with --own-model FILE "
                         "(api.design(..., model=...)) instead of --system matrix_file")
    if model is not None:
        if system not in (None, "matrix_file"):
            raise UsageError(f"--own-model names the system (matrix_file); it cannot go with --system {system}")
        system, own = "matrix_file", {"path": str(Path(model).expanduser().resolve())}
        name = name or f"{Path(model).stem}-designed"
    systems = {n: registry.get("system", n).description for n in registry.names("system")}
    if system is not None:
        registry.get("system", system)  # unknown names fail here, with a did-you-mean
    plugin = registry.get("llm_backend", backend)
    params = plugin.Params.model_validate(dict(llm_params or {}))
    if hasattr(plugin, "reset"):
        plugin.reset()
    client = LLMClient(plugin, params, LLMCache(cache_dir) if cache_dir else None,
                       Transcript(transcript) if transcript else None)
    metadata, param_names, notes = None, [], []
    if system is not None:
        metadata, param_names, note = _system_facts(registry, system, data_dir, own)
        if own and metadata is None:
            raise UsageError(f"{model}: cannot be read as a linear model ({note})")
        notes += [note] if note else []
        if own:
            notes.append(_model_facts(model, metadata))
    ctx = _context(registry)
    fallback = None
    try:
        try:
            profile, choice, metadata, names, more = _ask(client, description, systems, system, metadata, ctx,
                                                          single_agent, registry, data_dir)
        except (LLMUnavailable, LLMInvalidReply) as exc:  # unreachable, timed out, or a reply still invalid
            if getattr(params, "fallback", "none") != "rule_based":
                raise
            fallback = "rule_based"
            why = "LLM unavailable" if isinstance(exc, LLMUnavailable) else "LLM reply invalid"
            notes.append(f"{why} ({redact(str(exc))[:300]}); the rule-based decision tree answered")
            rule = registry.get("llm_backend", "rule_based")
            rule_client = LLMClient(rule, rule.Params(), records=client.records)
            profile, choice, metadata, names, more = _ask(rule_client, description, systems, system, metadata, ctx,
                                                          single_agent, registry, data_dir)
    finally:
        client.close()
    param_names = param_names or names
    notes += more
    if own:  # the file the user named is the system, whatever the description said
        profile = profile.model_copy(update={"system": "matrix_file", "system_params": {**profile.system_params, **own}})
    if profile.system is None or profile.system not in systems:
        read = ", ".join(f"{symbol} = {value}" for symbol, value in (
            ("N", profile.n_states), ("m", profile.n_inputs), ("p", profile.n_outputs)) if value is not None)
        read = f"{read}, " if read else ""
        raise UsageError(f"no registered system matches the description (the agent said {profile.system!r}; read: "
                         f"{read}{'linear' if profile.linear else 'nonlinear'} {profile.origin}"
                         f"{', constrained' if profile.constrained else ''}); name one with --system (registered: "
                         f"{', '.join(systems)}), give your own model with --own-model FILE, or write a system plugin")
    spec, more_notes = _pipeline_dict(description, profile, choice, param_names, registry, name)
    if evaluation is not None:
        spec["evaluation"] = dict(evaluation)
    said = horizons(spec, metadata)
    more_notes += _dc_gain_rule(spec, (metadata or {}).get("dc_gain_sigma_min"),
                                (metadata or {}).get("dc_gain_sigma_max"), registry)
    more_notes += _reference_rule(spec, registry)
    more_notes += _snapshot_rule(spec, registry)
    notes += more_notes
    yaml_text = render_yaml(spec, profile, choice, plugin.name, str(getattr(params, "model", "") or plugin.name),
                            fallback, notes, said, stated_evaluation=evaluation is not None)
    pipeline = parse_pipeline(yaml_text, f"<design:{spec['name']}>", registry)
    return DesignResult(yaml_text, pipeline, profile, choice, plugin.name,
                        str(getattr(params, "model", "") or plugin.name), notes, list(client.records), fallback)


def _valid_params(registry: Registry, kind: str, name: str, params: Mapping[str, Any], notes: list[str]) -> dict[str, Any]:
    try:
        registry.get(kind, name).Params.model_validate(dict(params))
        return dict(params)
    except ValidationError as exc:
        notes.append(f"{kind} {name!r}: proposed params {dict(params)} rejected "
                     f"({exc.error_count()} error(s)); the plugin's defaults apply")
        return {}


def _dc_gain_rule(spec: dict[str, Any], sigma_min: float | None, sigma_max: float | None,
                  registry: Registry) -> list[str]:
    """Integral action needs a nonsingular DC gain (full model and ROM); adjust the design accordingly.

    - rank-deficient G(0) (σ_min ≤ 1e-9 σ_max: a transmission zero at s = 0, e.g. velocity
      outputs): the integrator-augmented plant is not stabilizable, so integral action is dropped;
    - balanced truncation: ‖G(0) − G_r(0)‖₂ ≤ ‖G − G_r‖_∞ ≤ 2 Σ_{i>r} σᵢ ≤ tol, so tol = σ_min(G(0))/2
      gives σ_min(G_r(0)) ≥ σ_min(G(0))/2 > 0 (Weyl): the augmented ROM is stabilizable. Applied
      only when no truncation criterion was chosen.
    """
    rom, ctrl = spec["rom"], spec["control"]
    if not ctrl["params"].get("integral") or sigma_min is None or sigma_max is None:
        return []
    if sigma_min <= 1e-9 * max(sigma_max, 1e-300):
        ctrl["params"] = {**ctrl["params"], "integral": False}
        return [f"integral action dropped: the DC gain G(0) is rank-deficient (σ_min = {sigma_min:.3g}, "
                f"σ_max = {sigma_max:.3g}), so no integrator-augmented design is stabilizable"]
    if rom["plugin"] != "balanced_truncation":
        return []
    fields = registry.get("rom_method", rom["plugin"]).Params.model_fields
    if "tol" not in fields or any(rom["params"].get(k) is not None for k in ("tol", "rel_tol", "order")):
        return []
    rom["params"] = {**rom["params"], "tol": float(f"{sigma_min / 2:.4g}")}
    return [f"balanced_truncation tol = σ_min(G(0))/2 = {sigma_min / 2:.4g}: the H∞ bound then keeps the ROM's DC "
            "gain nonsingular, which the LQR's integral action needs"]


def _reference_rule(spec: dict[str, Any], registry: Registry) -> list[str]:
    """A sinusoidal reference is followed with a feedforward at its frequency: the DC maps
    [N_x; N_u] are wrong at ω (zero for velocity outputs, whose DC gain vanishes), the harmonic
    regulator equations are right (internal-model principle, Francis 1977). Applied when every
    scenario follows a sine of one period T and the controller takes ``reference_period``
    (unset): it becomes T."""
    evaluation, ctrl = spec["evaluation"], spec["control"]
    fields = registry.get("controller", ctrl["plugin"]).Params.model_fields
    if "reference_period" not in fields or ctrl["params"].get("reference_period") is not None:
        return []
    default = evaluation.get("reference") or {}
    references = [s.get("reference") or default for s in evaluation.get("scenarios") or [{}]]
    periods = {r.get("period") for r in references}
    if any(r.get("kind") != "sine" for r in references) or len(periods) != 1 or None in periods:
        return []
    (period,) = periods
    ctrl["params"] = {**ctrl["params"], "reference_period": period}
    return [(f"reference_period = {period:g} s: every scenario follows a sine of that period, so the "
             "feedforward solves the harmonic regulator equations at its frequency instead of the DC maps")]


def _snapshot_rule(spec: dict[str, Any], registry: Registry) -> list[str]:
    """A ROM method that fits one-step pairs or derivatives (``consecutive_snapshots``) needs
    every sample of the training experiment: ``data.max_snapshots: all`` (whatever the sample
    time the system is finally run at)."""
    plugin = registry.get("rom_method", spec["rom"]["plugin"])
    if not plugin.consecutive_snapshots:
        return []
    spec["data"]["max_snapshots"] = "all"
    return [(f"data.max_snapshots = all: {plugin.name} fits consecutive samples, so the training experiment "
             "keeps every one")]


def _pipeline_dict(description: str, profile: SystemProfile, choice: DesignChoice, parameters: list[str],
                   registry: Registry, name: str | None) -> tuple[dict[str, Any], list[str]]:
    notes: list[str] = []
    scenarios: list[dict[str, Any]] = [{"name": "nominal"}]
    if parameters:
        p = parameters[0]
        scenarios += [{"name": f"{p}{'-' if s < 1 else '+'}{abs(round((s - 1) * 100))}pct", "perturbation": {p: s}}
                      for s in PERTURBATION_SCALES]
    spec = {
        "name": name or f"{profile.system}-designed",
        "description": " ".join(description.split())[:500],
        "system": {"plugin": profile.system,
                   "params": _valid_params(registry, "system", profile.system, profile.system_params, notes)},
        "data": {"excitation": {"plugin": choice.excitation,
                                "params": _valid_params(registry, "excitation", choice.excitation,
                                                        choice.excitation_params, notes)}},
        "rom": {"plugin": choice.rom_method,
                "params": _valid_params(registry, "rom_method", choice.rom_method, choice.rom_params, notes)},
        "control": {"plugin": choice.controller,
                    "params": _valid_params(registry, "controller", choice.controller, choice.controller_params, notes)},
        "evaluation": {"scenarios": scenarios},
        "llm": {"plugin": "rule_based"},
        "design_loop": {"iterations": DESIGN_ITERATIONS},
    }
    return spec, notes


def horizons(spec: dict[str, Any], metadata: Mapping[str, Any] | None) -> dict[str, str]:
    """Write ``data.duration`` and ``evaluation.duration`` from the system's time scales: the
    stages' defaults (10 and 12 τ_dom), capped at :data:`STEP_BUDGET` samples of the system's
    sample time; a duration the section already has is kept. Returns the comment that states
    each choice, by section."""
    if not metadata or not metadata.get("dominant_time_constant") or not metadata.get("sample_time"):
        return {}
    tau, Ts = float(metadata["dominant_time_constant"]), float(metadata["sample_time"])
    said = {}
    for section, multiple in (("data", 10.0), ("evaluation", 12.0)):
        if spec[section].get("duration") is not None:
            continue
        wanted = multiple * tau
        steps = wanted / Ts
        if steps > STEP_BUDGET:
            duration = STEP_BUDGET * Ts
            said[section] = (f"duration: {multiple:g} τ_dom = {wanted:.4g} s would be {steps:,.0f} samples at "
                             f"Ts = {Ts:g} s; capped at the {STEP_BUDGET:,}-sample budget: {duration:.4g} s "
                             f"({duration / tau:.2g} τ_dom)")
        else:
            duration = wanted
            said[section] = f"duration: {multiple:g} τ_dom = {wanted:.4g} s ({steps:,.0f} samples at Ts = {Ts:g} s)"
        spec[section]["duration"] = float(f"{duration:.6g}")
    return said


def _comment(text: str, indent: str = "") -> str:
    return "\n".join(f"{indent}# {line}".rstrip() for line in text.splitlines()) + "\n"


def _block(key: str, value: Any) -> str:
    if not isinstance(value, (dict, list)):
        return yaml.safe_dump({key: value}, sort_keys=False, allow_unicode=True, default_flow_style=False, width=100)
    return yaml.safe_dump({key: value}, sort_keys=False, allow_unicode=True, default_flow_style=None, width=100)


def render_yaml(spec: Mapping[str, Any], profile: SystemProfile, choice: DesignChoice, backend: str, model: str,
                fallback: str | None, notes: list[str], horizons: Mapping[str, str] | None = None,
                stated_evaluation: bool = False) -> str:
    """The pipeline as YAML with a comment giving the rationale above each section
    (``horizons``: what :func:`horizons` said about each section's duration; ``stated_evaluation``:
    the evaluation section is the problem's, not the default one)."""
    horizons = horizons or {}
    tau = profile.dominant_time_constant
    facts = (f"{profile.origin}, {'linear' if profile.linear else 'nonlinear'}, N = {profile.n_states}, "
             f"m = {profile.n_inputs}, p = {profile.n_outputs}, "
             f"τ_dom = {f'{tau:.4g} s' if isinstance(tau, (int, float)) else tau}, "
             f"constrained: {profile.constrained}, objective: {profile.objective}")
    header = (f"Designed by `aurora design` (Central Agent, backend {backend}, model {model}"
              f"{', fallback ' + fallback if fallback else ''}).\nProblem: {spec['description']}\nProfile: {facts}")
    if profile.evidence:
        header += "\nEvidence: " + "; ".join(profile.evidence)
    out = _comment(header)
    for note in notes:
        out += _comment(f"Note: {note}")
    out += "\n" + _block("name", spec["name"]) + _block("description", spec["description"]) + "\n"
    out += _comment(f"System: {spec['system']['plugin']} (registered plugin; params default unless set)")
    out += _block("system", spec["system"]) + "\n"
    out += _comment(f"Excitation: {choice.excitation_rationale}")
    out += (_comment(f"Data {horizons['data']}") if "data" in horizons else "") + _block("data", spec["data"]) + "\n"
    out += _comment(f"ROM: {choice.rom_rationale}") + _block("rom", spec["rom"]) + "\n"
    out += _comment(f"Controller: {choice.controller_rationale}") + _block("control", spec["control"]) + "\n"
    out += _comment("Evaluation: the one the problem states" if stated_evaluation else
                    "Evaluation: nominal plant and ±20 % on the dominant physical parameter (paper Sec. 4)")
    out += _comment(f"Evaluation {horizons['evaluation']}") if "evaluation" in horizons else ""
    out += _block("evaluation", spec["evaluation"]) + "\n"
    out += _comment("Open choices at run time (plugin: auto) use the offline decision tree")
    out += _block("llm", spec["llm"]) + "\n"
    out += _comment("Design loop (Algorithm 1, Phase 1): design, evaluate on the full model, diagnose (Definition 1)\n"
                    "and redesign only the responsible node, at most this many times; `aurora run` writes the\n"
                    "final design to design.yaml. Remove the section to design once.")
    out += _block("design_loop", spec["design_loop"])
    return out
