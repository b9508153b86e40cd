"""``rule_based`` LLM backend: the deterministic, offline decision tree (paper: Scripted Pipeline).

It answers the Central Agent's structured questions (:mod:`aurora_flow.agent_schemas`) from
the facts in ``context`` — never from free text it would have to understand:

Extraction (``SystemProfile``) from a plain description plus, when the system is known, its
metadata (which wins over the text for numbers): the text is read with hyphens and
underscores as spaces; the system is the plugin name or alias with the longest match
(``CD player`` → ``cdplayer``; "steel rail profile … heat conduction" is the steel profile,
not the heat plate), else the closest misspelling of one (difflib ratio ≥ 0.88: "cd pleyer"); PDE if the metadata says so or the text names a field equation (heat,
thermal, diffusion, FEM, PDE…); nonlinear only if the text says "nonlinear"; dimensions and time
constants from "N = 270", "about 5000 states", "3 inputs", "seven actuators", "six sensors",
"time constant 2 s"; constraints only when the text asks for them, and not when it negates them
(:func:`constraint_cue`: "constraint", "saturation", "input/actuator/torque limits", "actuator
range", "must not exceed", a bound written as a range; "no", "without", "not", "never", "un-"
before the cue cancel it). Input limits in the metadata alone are handled by clipping and do
not make a problem "constrained".

Selection (``DesignChoice``, paper Sec. 3.1, Central and Data Agents):

- ROM: Koopman / DMD cues → ``dmdc`` (or ``dmd``); a nonlinear PDE → ``pod_deim``, a
  nonlinear ODE → ``sindy``, each if registered;
  PDE or energy-dominant → ``pod_galerkin``; linear ODE input–output problem →
  ``balanced_truncation``; each falls back to ``pod_galerkin`` when its plugin is absent;
- controller: LQR for unconstrained linear problems; ``nonlinear_mpc`` for nonlinear ones; MPC
  (``linear_mpc`` or ``mpc``) for constrained linear ones, falling back to ``lqr`` (with
  clipping) when no MPC is registered;
- excitation matched to the ROM: the ROM plugin's ``preferred_excitation`` if registered,
  else PRBS for POD-Galerkin, multisine for DMD, impulse/step for balanced truncation, else PRBS;
- params: only those the chosen plugin's ``Params`` declares (e.g. POD energy 0.995, the
  paper's value); everything else keeps the plugin's defaults.

``choose`` (for ``plugin: auto`` slots) applies the same rules to one question; its
``redesign`` question is the design loop's routing (:func:`select_redesign`).
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

from pydantic import BaseModel

from aurora_flow.contracts import Decision, LLMBackendPlugin, NoParams, PluginParams
from aurora_flow.hookspecs import hookimpl

EXCITATION_FOR_METHOD = {
    "pod_galerkin": "prbs",
    "dmdc": "multisine",
    "dmd": "multisine",
    "balanced_truncation": "impulse",
    "sindy": "prbs",
    "pod_deim": "multisine",
}
EXCITATION_FALLBACKS = {"impulse": ("step", "prbs"), "step": ("impulse", "prbs"), "multisine": ("prbs",)}

#: aliases a plain description may use for a registered system plugin
SYSTEM_ALIASES: dict[str, tuple[str, ...]] = {
    "cdplayer": ("cd player", "cd-player", "compact disc"),
    "building": ("building", "los angeles hospital"),
    "iss1r": ("iss 1r", "iss-1r", "iss component 1r", "space station 1r", "iss1r"),
    "iss12a": ("iss 12a", "iss-12a", "iss component 12a", "space station 12a", "iss12a"),
    "steel_profile": ("steel profile", "steel-profile", "rail profile", "steel rail", "cooling of steel"),
    "heat2d": ("heat plate", "2-d heat", "2d heat", "heated plate", "plate with heaters", "heat conduction on a plate"),
    "msd_chain": ("mass-spring-damper", "mass spring damper", "spring-mass chain"),
}
PDE_WORDS = ("pde", "partial differential", "heat", "thermal", "diffusion", "conduction", "finite element", "fem",
             "finite-element", "finite difference", "plate", "temperature field")
CONSTRAINT_WORDS = ("constraint", "constrained", "saturat", "must not exceed", "must stay", "bounded input",
                    "input bound", "hard limit", "state limit", "input limit", "actuator limit", "torque limit",
                    "thrust limit", "voltage limit", "force limit", "limits on the input", "limited input",
                    "actuator range", "input range", "bounds on the input", "bounded actuat")
#: words that, within a few words before a cue, negate it ("no input limits", "without saturation")
NEGATIONS = ("no", "not", "without", "never", "free of", "ignore", "ignoring", "neglect", "neglecting", "nor")
#: a bound written as a range: "|u| ≤ 2", "u in [-1, 1]", "between -3 and 3 N", "±2 n·m" — not a
#: relative variation ("robust to ±20 % changes of mass" is a perturbation, not an input bound)
RANGE_PATTERNS = (r"\|\s*u\w*\s*\|\s*(?:<=|≤|<)", r"\bu\w*\s*(?:∈|in)\s*\[", r"between\s*[-−]\s*[\d.]+\s*and\s*[\d.]+",
                  r"(?:±|\+/-)\s*[\d.]+(?![\d.]|\s*(?:%|percent\b|per cent\b))")
NUMBER_WORDS = {w: i for i, w in enumerate(("zero", "one", "two", "three", "four", "five", "six", "seven", "eight",
                                              "nine", "ten", "eleven", "twelve"))}
INPUT_NOUNS = ("inputs?", "actuators?", "heaters?", "nozzles?", "motors?", "rotors?", "controls?", "control inputs?")
OUTPUT_NOUNS = ("outputs?", "sensors?", "measurements?", "measured outputs?")
KOOPMAN_WORDS = ("koopman", "dmd", "dynamic mode decomposition", "black-box", "black box", "data only",
                 "only measured data")
IO_WORDS = ("input-output", "input–output", "input/output", "transfer", "vibration", "attitude", "servo",
            "disturbance rejection", "tracking")
OBJECTIVES = (("vibration", "vibration suppression"), ("attitude", "attitude tracking"),
              ("track", "tracking"), ("thermal", "thermal regulation"), ("temperature", "thermal regulation"),
              ("regulat", "regulation"))


def _number(text: str) -> int:
    return NUMBER_WORDS[text] if text in NUMBER_WORDS else int(text.replace(",", "").replace("_", ""))


def normalized(description: str) -> str:
    """Lower case, hyphens and underscores read as spaces, whitespace collapsed."""
    return re.sub(r"\s+", " ", re.sub(r"(?<=\w)[-_‐–](?=\w)", " ", description.lower())).strip()


def constraint_cue(text: str) -> tuple[str | None, str | None]:
    """(the first constraint cue that is not negated, the first negated one) in normalized text.

    A cue is negated when a negation word stands within the four words before it in the same
    clause, or when it is written with the prefix "un" ("unconstrained", "unbounded")."""
    asked = negated = None
    for clause in re.split(r"[.;,:!?]|\bbut\b|\bhowever\b", text):
        for cue in CONSTRAINT_WORDS:
            for hit in re.finditer(rf"(?<![a-z]){re.escape(cue)}", clause):
                before = clause[:hit.start()].split()[-4:]
                if _has_negation(before) or re.search(rf"\bun{re.escape(cue)}", clause):
                    negated = negated or cue
                else:
                    asked = asked or cue
        if asked is None:
            asked = next((f"bound {m.group(0).strip()!r}" for pat in RANGE_PATTERNS
                          if (m := re.search(pat, clause))), None)
    if asked is None and re.search(r"\bun(?:constrained|bounded|limited|saturated)\b", text):
        negated = negated or "unconstrained"
    return asked, negated


#: how close a run of words must be to an alias (difflib ratio) to be read as a misspelling of it
TYPO_RATIO = 0.88


def _misspelled_alias(text: str, systems: Sequence[str]) -> tuple[str, str, str] | None:
    """(system, alias, the words written) for the closest near-match of an alias of at least
    five letters ("cd pleyer" → "cd player"), or None when no run of words is that close."""
    import difflib

    words = text.split()
    best: tuple[float, str, str, str] | None = None
    for name in systems:
        for alias in {normalized(a) for a in (name, *SYSTEM_ALIASES.get(name, ()))}:
            k = len(alias.split())
            if len(alias) < 5:
                continue
            for i in range(len(words) - k + 1):
                written = re.sub(r"[^\w ]", "", " ".join(words[i:i + k]))
                ratio = difflib.SequenceMatcher(None, written, alias).ratio()
                if ratio >= TYPO_RATIO and (best is None or ratio > best[0]):
                    best = (ratio, name, alias, written)
    return None if best is None else best[1:]


def _has_negation(words: Sequence[str]) -> bool:
    """Whether a negation (whole words: "no", "free of", …) stands among ``words``."""
    return any(words[i:i + len(n.split())] == n.split() for n in NEGATIONS for i in range(len(words)))


def _count(text: str, nouns: Sequence[str]) -> int | None:
    """"3 inputs", "seven actuators", "four heaters"; None when the text gives no count."""
    number = r"(\d+|(?<![a-z])(?:" + "|".join(NUMBER_WORDS) + r"))"
    m = re.search(rf"(?<![\d.,]){number}\s+(?:[a-z]+\s+)?(?:{'|'.join(nouns)})\b", text)
    return _number(m.group(1)) if m else None


_TIME_UNITS = {"ms": 1e-3, "s": 1.0, "sec": 1.0, "second": 1.0, "seconds": 1.0, "min": 60.0, "minute": 60.0,
               "minutes": 60.0, "h": 3600.0, "hour": 3600.0, "hours": 3600.0}


def extract_profile(description: str, metadata: Mapping[str, Any] | None, systems: Sequence[str],
                    forced_system: str | None = None) -> dict[str, Any]:
    """The ``SystemProfile`` fields (as a dict) of a plain description (see module docstring)."""
    text = normalized(description)
    evidence: list[str] = []
    system = forced_system
    if system is None:
        hits = []
        for name in systems:
            aliases = {normalized(a) for a in (name, *SYSTEM_ALIASES.get(name, ()))}
            found = [a for a in aliases if re.search(rf"(?<![a-z0-9]){re.escape(a)}(?![a-z0-9])", text)]
            if found:
                hits.append((max(len(a) for a in found), name, max(found, key=len)))
        if hits:
            hits.sort(key=lambda h: -h[0])  # the most specific mention wins; registry order breaks ties
            _, system, alias = hits[0]
            evidence.append(f"system {system!r}: the description mentions {alias!r}")
            evidence += [f"also mentioned: {name!r} ({a!r}), less specific" for _, name, a in hits[1:]]
        else:
            typo = _misspelled_alias(text, systems)
            if typo is not None:
                system, alias, written = typo
                evidence.append(f"system {system!r}: the description's {written!r} reads as {alias!r}")
    profile: dict[str, Any] = {"system": system, "system_params": {}}

    pde_hit = next((w for w in PDE_WORDS if re.search(rf"(?<![a-z]){re.escape(w)}", text)), None)
    profile["origin"] = "PDE" if pde_hit else "ODE"
    if pde_hit:
        evidence.append(f"PDE: the description mentions {pde_hit!r}")
    profile["linear"] = "nonlinear" not in text and "non-linear" not in text
    if not profile["linear"]:
        evidence.append("nonlinear: the description says so")

    m = re.search(r"\bn\s*=\s*([\d,_]+)", text) or re.search(
        r"([\d,]+)\s*(?:states|state variables|degrees of freedom|dofs?\b| dimensional|unknowns)", text)
    profile["n_states"] = _number(m.group(1)) if m else None
    profile["n_inputs"], profile["n_outputs"] = _count(text, INPUT_NOUNS), _count(text, OUTPUT_NOUNS)
    if profile["n_inputs"] is None and ("siso" in text or "single input" in text):
        profile["n_inputs"] = profile["n_outputs"] = 1
    tm = re.search(r"time constants?\s*(?:of|is|≈|~|about|=)?\s*([\d.]+(?:e-?\d+)?)\s*([a-z]+)", text)
    if tm and tm.group(2) in _TIME_UNITS:
        profile["dominant_time_constant"] = float(tm.group(1)) * _TIME_UNITS[tm.group(2)]

    constraint, negated = constraint_cue(text)
    profile["constrained"] = constraint is not None
    profile["constraints"] = [f"text: {constraint!r}"] if constraint else []
    if constraint:
        evidence.append(f"constrained: the description mentions {constraint!r}")
    elif negated:
        evidence.append(f"unconstrained: the description negates {negated!r}")
    profile["objective"] = next((obj for cue, obj in OBJECTIVES if cue in text), "regulation")
    koopman = next((w for w in KOOPMAN_WORDS if w in text), None)
    profile["koopman_linearizable"] = koopman is not None
    if koopman:
        evidence.append(f"Koopman/DMD: the description mentions {koopman!r}")

    if metadata:  # the built model's facts win over the text for numbers and class
        for key in ("origin", "linear", "n_states", "n_inputs", "n_outputs", "dominant_time_constant",
                    "fastest_time_constant"):
            if metadata.get(key) is not None:
                profile[key] = metadata[key]
        if profile["objective"] == "regulation" and metadata.get("objective"):
            profile["objective"] = str(metadata["objective"])
        evidence.append(f"metadata of system {metadata.get('name')!r}: origin {metadata.get('origin')}, "
                        f"N = {metadata.get('n_states')}, m = {metadata.get('n_inputs')}, p = {metadata.get('n_outputs')}")
    io_hit = next((w for w in IO_WORDS if w in text), None)
    profile["energy_dominant"] = profile["origin"] == "PDE" or "energy" in text or "snapshot" in text
    profile["input_output"] = profile["linear"] and not profile["energy_dominant"] and (
        io_hit is not None or profile["origin"] == "ODE")
    profile["evidence"] = evidence
    return profile


def _first(candidates: Sequence[str], registered: Sequence[str]) -> str | None:
    return next((c for c in candidates if c in registered), None)


def select_rom(profile: Mapping[str, Any], registered: Sequence[str]) -> tuple[str, str]:
    """(ROM method, rationale) by the Central Agent's decision tree."""
    fallback = _first(("pod_galerkin",), registered) or registered[0]
    if profile.get("koopman_linearizable"):
        name, why = _first(("dmdc", "dmd"), registered), "Koopman-linearizable, data-driven dynamics → DMD"
    elif not profile.get("linear", True) and profile.get("origin") == "PDE":
        name, why = _first(("pod_deim", "sindy", "dmdc"), registered), "nonlinear PDE field → POD-DEIM"
    elif not profile.get("linear", True):
        name, why = _first(("sindy", "pod_deim", "dmdc"), registered), "nonlinear ODE dynamics → SINDy"
    elif profile.get("origin") == "PDE" or profile.get("energy_dominant"):
        name, why = _first(("pod_galerkin",), registered), "energy-dominant PDE field → POD-Galerkin"
    elif profile.get("input_output"):
        name, why = _first(("balanced_truncation",), registered), "linear input–output ODE problem → balanced truncation"
    else:
        name, why = fallback, "no class-specific rule applies → POD-Galerkin"
    if name is None:
        return fallback, f"{why}, but that plugin is not registered; falling back to {fallback!r}"
    return name, why


def select_controller(profile: Mapping[str, Any], registered: Sequence[str]) -> tuple[str, str]:
    """(controller, rationale): LQR for unconstrained linear, MPC for constrained or nonlinear."""
    fallback = _first(("lqr",), registered) or registered[0]
    if not profile.get("linear", True):
        mpc = _first(("nonlinear_mpc", "nmpc", "linear_mpc", "mpc"), registered)
        if mpc:
            nonlinear = mpc in ("nonlinear_mpc", "nmpc")
            return mpc, ("nonlinear dynamics → nonlinear MPC on the ROM" if nonlinear
                         else "nonlinear dynamics → MPC (no nonlinear MPC registered)")
    if profile.get("constrained") or not profile.get("linear", True):
        reason = "explicit constraints" if profile.get("constrained") else "nonlinear dynamics"
        mpc = _first(("linear_mpc", "mpc", "nmpc"), registered)
        if mpc:
            return mpc, f"{reason} → MPC"
        return fallback, f"{reason} → MPC, but no MPC plugin is registered; {fallback!r} with input clipping instead"
    note = "" if fallback == "lqr" else f" (not registered; {fallback!r} instead)"
    return fallback, f"unconstrained linear problem → LQR{note}"


def select_excitation(rom_method: str, preferred: str | None, registered: Sequence[str]) -> tuple[str, str]:
    wanted = preferred or EXCITATION_FOR_METHOD.get(rom_method, "prbs")
    for candidate in (wanted, *EXCITATION_FALLBACKS.get(wanted, ()), "prbs"):
        if candidate in registered:
            note = "" if candidate == wanted else f" ({wanted!r} is not registered)"
            return candidate, f"excitation {candidate!r} is matched to ROM method {rom_method!r} (Data Agent rule){note}"
    return registered[0], f"no matched excitation registered; using {registered[0]!r}"


#: parameter choices from the paper, applied only where the plugin's Params has the field
PAPER_PARAMS: dict[str, dict[str, Any]] = {
    "pod_galerkin": {"energy": 0.995},
    "lqr": {"rho": 1.0, "integral": True},
}


def design_choice(profile: Mapping[str, Any], registered: Mapping[str, Sequence[str]],
                  preferred_excitation: Mapping[str, str | None], param_fields: Mapping[str, Sequence[str]]) -> dict[str, Any]:
    """The ``DesignChoice`` fields for a profile, among the registered plugins."""
    rom, rom_why = select_rom(profile, registered["rom_method"])
    ctrl, ctrl_why = select_controller(profile, registered["controller"])
    exc, exc_why = select_excitation(rom, preferred_excitation.get(rom), registered["excitation"])

    def params(name: str) -> dict[str, Any]:
        fields = set(param_fields.get(name, ()))
        return {k: v for k, v in PAPER_PARAMS.get(name, {}).items() if k in fields}

    return {"rom_method": rom, "rom_params": params(rom), "rom_rationale": rom_why,
            "controller": ctrl, "controller_params": params(ctrl), "controller_rationale": ctrl_why,
            "excitation": exc, "excitation_params": {}, "excitation_rationale": exc_why}


class RuleBasedBackend(LLMBackendPlugin):
    name: ClassVar[str] = "rule_based"
    version: ClassVar[str] = "0.2.0"
    Params: ClassVar[type[PluginParams]] = NoParams
    description: ClassVar[str] = "deterministic offline decision tree (the paper's Scripted Pipeline)"
    structured_native: ClassVar[bool] = True

    def choose(self, question: str, options: Sequence[str], context: Mapping[str, Any], params: PluginParams,
               *, cache_dir: str | None = None) -> Decision:
        options = list(options)
        if question == "excitation":
            method = context.get("rom_method", "")
            choice, why = select_excitation(method, context.get("preferred_excitation"), options)
            return Decision(question, choice, why)
        if question == "rom_method":
            choice, why = select_rom(context.get("profile", context), options)
            return Decision(question, choice, why)
        if question == "controller":
            choice, why = select_controller(context.get("profile", context), options)
            return Decision(question, choice, why)
        if question == "redesign":
            choice, why = select_redesign(options, context)
            return Decision(question, choice, why)
        raise ValueError(f"the rule-based backend has no rule for {question!r}")

    def complete_json(self, messages: Sequence[Mapping[str, str]], schema: type[BaseModel], params: PluginParams,
                      context: Mapping[str, Any] | None = None) -> tuple[BaseModel, Any]:
        from aurora_flow.llm import CallRecord

        start = time.perf_counter()
        ctx = context or {}
        kind = schema.__name__
        if kind == "SystemProfile":
            answer = extract_profile(ctx.get("description", ""), ctx.get("metadata"), ctx.get("systems", ()),
                                     ctx.get("system"))
        elif kind == "DesignChoice":
            answer = design_choice(ctx["profile"], ctx["registered"], ctx.get("preferred_excitation", {}),
                                   ctx.get("param_fields", {}))
        elif kind == "SingleAgentDesign":
            profile = extract_profile(ctx.get("description", ""), ctx.get("metadata"), ctx.get("systems", ()),
                                      ctx.get("system"))
            answer = {"profile": profile, "choice": design_choice(profile, ctx["registered"],
                                                                  ctx.get("preferred_excitation", {}),
                                                                  ctx.get("param_fields", {}))}
        else:
            raise NotImplementedError(f"the rule-based backend cannot answer {kind!r}; use an LLM backend")
        return schema.model_validate(answer), CallRecord(self.name, "decision-tree",
                                                         seconds=time.perf_counter() - start)


def select_redesign(options: Sequence[str], ev: Mapping[str, Any]) -> tuple[str, str]:
    """The design loop's routing (:mod:`aurora_flow.design_loop`): Definition 1's zones on the
    ROM error ε, then the controller's evidence; ``stop`` when nothing applicable is left."""
    def first(prefix: str) -> str | None:
        return next((o for o in options if o.startswith(prefix)), None)

    rom = first("rom.order=")
    rhos = [o for o in options if o.startswith("control.rho=")]
    current = math.nan if ev.get("rho") is None else float(ev["rho"])
    gentler = next((o for o in rhos if float(o.split("=", 1)[1]) > current), None)
    bolder = next((o for o in rhos if float(o.split("=", 1)[1]) < current), None)
    eps, lo, hi = ev.get("rom_error"), ev["rho_lo"], ev["rho_hi"]
    eps_text = "n/a" if eps is None else f"{eps:.3g}"
    rom_state = f"ROM accurate (ε = {eps_text})" if eps is not None and eps < lo else f"no richer ROM left (ε = {eps_text})"
    failed = ev.get("failed_nodes", ())
    if "rom" in failed or "data" in failed:
        return "stop", f"stop: the {'/'.join(failed)} node failed; nothing to diagnose"
    if ev.get("rom_failed_checks") or (eps is not None and eps > hi):
        why = (f"C1: ROM error ε = {eps:.3g} > ρ_hi = {hi:g}" if eps is not None and eps > hi else
               f"C1: ROM checks failed ({', '.join(ev['rom_failed_checks'])})")
        if rom:
            return rom, f"{why} → enrich the ROM ({rom})"
    elif eps is not None and eps >= lo:
        if rom:
            return rom, f"indeterminate: ρ_lo = {lo:g} ≤ ε = {eps:.3g} ≤ ρ_hi = {hi:g} → escalate to a richer ROM ({rom})"
    if "control" in failed:
        return "stop", "stop: the control node failed although the ROM is accurate; nothing to retune"
    fragile = ev.get("control_failed_checks") or ev.get("unstable_scenarios")
    saturated = ev.get("saturation", 0.0) > ev["saturation_hi"]
    if fragile or saturated:
        cause = (f"failed {', '.join(ev.get('control_failed_checks') or [])}" if ev.get("control_failed_checks") else
                 "unstable scenarios" if ev.get("unstable_scenarios") else
                 f"saturation {ev['saturation']:.2f} > {ev['saturation_hi']:g}")
        if gentler:
            return gentler, f"C3: {rom_state}, controller fragile ({cause}) → gentler ({gentler})"
        if rom:
            return rom, f"escalate: C3 ({cause}) with no gentler design left → a richer ROM ({rom})"
        return "stop", f"C3 ({cause}) but no gentler design is left to try"
    if ev.get("slow_loop"):
        cause = f"stable but slower than its radius bound ({', '.join(ev['slow_loop'])})"
        if bolder:
            return bolder, f"C3: {rom_state}, the loop is {cause} → bolder ({bolder})"
        if rom:
            return rom, f"escalate: C3 (the loop is {cause}) with no bolder design left → a richer ROM ({rom})"
        return "stop", f"C3 (the loop is {cause}) but no bolder design is left to try"
    ratio, tol = ev.get("j_ratio"), ev["j_tolerance"]
    if isinstance(ratio, float) and ratio <= 1.0 + tol:
        return "stop", f"J/J* = {ratio:.3f} ≤ {1 + tol:g}: the design is at its yardstick"
    at = f"J/J* = {ratio:.3f}" if isinstance(ratio, float) else f"J = {ev.get('j_track')}"
    share, share_min = ev.get("input_cost_share"), ev.get("input_share_min", 1e-3)
    inactive = isinstance(share, float) and share < share_min  # a smaller ρ cannot change a cheap-control gain
    why = f", input weight inactive (input cost share {share:.2g} < {share_min:g})" if inactive else ""
    for side in (["gentler"] if inactive else ["bolder", "gentler"]):
        option = gentler if side == "gentler" else bolder
        if option:
            inside = (", inside the bracket of a probe that tracked better but failed a check"
                      if side in (ev.get("bracketed") or ()) else "")
            return option, f"C3: {rom_state}, {at}{why}{inside} → {side} ({option})"
    if rom:  # Remark "Indeterminate Cases": the routed response is used up, the Central Agent escalates
        return rom, f"escalate: {at} and the C3 retunes are used up → a richer ROM ({rom})"
    return "stop", "nothing routes: every applicable redesign was tried"


@hookimpl
def aurora_llm_backends() -> list[LLMBackendPlugin]:
    return [RuleBasedBackend()]
