"""The paper's tables rebuilt from ``aurora bench``'s measurements, each beside the paper's
numbers (:mod:`aurora_flow.bench.claims`).

A table is a plain dict (it goes to results.json as is): ``{id, title, columns: [{key, label,
paper}], rows: [{key: value or cell}], notes: [...], commands: [...]}``. A measured cell is
``{ours, paper, ci, diff, stable, note}``: ``ci`` the 95 % percentile bootstrap interval
(B = 1000, the paper's protocol) over the values the number averages, ``diff`` = (ours −
paper)/paper, ``note`` why a number is absent (not run, unstable, failed, not producible
offline). Readings of the paper's protocol a table relies on are named in its notes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from aurora_flow.algorithms.metrics import bootstrap_ci
from aurora_flow.bench import claims
from aurora_flow.bench.catalog import (
    ABLATION_SYSTEMS,
    BENCHMARKS,
    DWELL_SYSTEMS,
    ROUTING_SYSTEMS,
    Benchmark,
)
from aurora_flow.bench.measure import Measurement

TABLES = ("systems", "performance", "j_track", "adaptation", "dwell", "routing", "ablation", "cost")
TITLES = {
    "systems": "Benchmark systems",
    "performance": "Performance comparison",
    "j_track": "Closed-loop tracking error J_track (%) under ±20 % perturbation",
    "adaptation": "Adaptation efficiency",
    "dwell": "Dwell-time verification (Theorem 1)",
    "routing": "Diagnostic routing accuracy (%)",
    "ablation": "Ablation: mean J_track (%)",
    "cost": "Computational cost per system",
}
METHODS = (("expert", "Expert"), ("gain_scheduled", "GS"), ("rls", "RLS-A"),
           ("aurora", "AURORA, pipeline file"))
NOT_RUN = "not run (select it with --systems)"
OFFLINE = "needs an LLM backend: the offline rule-based backend generates no plugin code"


def cell(ours: Any, paper: Any = None, *, values: Sequence[float] = (), stable: bool | None = None,
         note: str | None = None) -> dict[str, Any]:
    """A measured cell: ``ours`` beside ``paper``, with the bootstrap CI of the mean of ``values``."""
    finite = [float(v) for v in values if isinstance(v, (int, float)) and math.isfinite(v)]
    ci = list(bootstrap_ci(finite)) if len(finite) > 1 and len(finite) == len(values) else None
    diff = ((ours - paper) / abs(paper) if isinstance(ours, (int, float)) and isinstance(paper, (int, float))
            and paper and math.isfinite(ours) else None)
    return {"ours": ours, "paper": paper, "ci": ci, "diff": diff, "stable": stable, "note": note}


def _result(measurements: Mapping[str, Measurement], name: str) -> tuple[dict[str, Any] | None, str | None]:
    """(result, why absent) of measurement ``name``."""
    m = measurements.get(name)
    if m is None:
        return None, NOT_RUN
    if m.error:
        return None, f"failed: {m.error}"
    return m.result, None


def _commands(measurements: Mapping[str, Measurement], prefixes: Sequence[str]) -> list[str]:
    return [m.command for name, m in measurements.items() if name.split("-", 1)[0] in prefixes]


def _mean_cell(compare: Mapping[str, Any], mode: str, paper: Any) -> dict[str, Any]:
    """A mode's mean J_track over the scenarios with its CI; ✗ when one is unstable."""
    rows = [r for r in compare["scenarios"] if mode in r]
    values = [r[mode]["j_track"] for r in rows]
    stable = all(r[mode]["stable"] for r in rows)
    mean = compare["mean"][mode]["all"]
    failed = next((f["error"] for f in compare.get("failed", []) if f["mode"] == mode), None)
    note = f"failed: {failed}" if failed else (None if stable else
                                              f"unstable on {sum(not r[mode]['stable'] for r in rows)} scenarios")
    return cell(mean, paper, values=values if stable else (), stable=stable, note=note)


# ----------------------------------------------------------------------------- tables


def systems(selected: Sequence[Benchmark], measurements: Mapping[str, Measurement],
            reports: Mapping[str, dict[str, Any] | str]) -> dict[str, Any]:
    rows = []
    for b in BENCHMARKS:
        paper = claims.SYSTEMS[b.key]
        rep = reports.get(b.key)
        if not isinstance(rep, dict):
            rows.append({"system": b.label, "note": rep or NOT_RUN})
            continue
        rows.append({"system": b.label, "type": cell("linear" if rep["linear"] else "nonlinear", paper["type"]),
                     "origin": cell(rep["origin"], paper["origin"]), "N": cell(rep["n_states"], paper["N"]),
                     "m": cell(rep["n_inputs"], paper["m"]), "p": cell(rep["n_outputs"], paper["p"]),
                     "objective": cell(rep["objective"], paper["objective"]), "pipeline": f"pipelines/{b.key}.yaml"})
    return {"id": "systems", "title": TITLES["systems"],
            "columns": _columns([("system", "System", False), ("type", "Type", True), ("origin", "Origin", True),
                                 ("N", "N", True), ("m", "m", True), ("p", "p", True),
                                 ("objective", "Objective", True), ("pipeline", "Pipeline", False)]),
            "rows": rows,
            "notes": ["From each pipeline's system plugin (`aurora plan FILE` shows the same), built alone.",
                      ("Where N differs from the paper's it is the model this project builds: the steel profile "
                      "pipeline uses the 1357-state refinement; the robots' N counts the states of the "
                      "flexible models built from example-robot-data (docs/robots.md).")],
            "commands": ["(Python) aurora_flow.api.system_report(FILE)"]}


def j_track(selected: Sequence[Benchmark], measurements: Mapping[str, Measurement]) -> dict[str, Any]:
    rows = []
    backends = agent_backends(measurements)
    for b in selected:
        paper = claims.J_TRACK[b.key]
        row: dict[str, Any] = {"system": b.label}
        expert, why_e = _result(measurements, f"expert-{b.key}")
        row["expert"] = _mean_cell(expert, "none", paper["expert"]) if expert else cell(None, paper["expert"], note=why_e)
        compare, why = _result(measurements, f"compare-{b.key}")
        for mode, _ in METHODS[1:]:
            row[mode] = _mean_cell(compare, mode, paper[mode]) if compare else cell(None, paper[mode], note=why)
        for backend in backends:
            agent, why_a = _result(measurements, f"agent-{b.key}-{backend}")
            p_agent = None if backend == "rule_based" else paper["aurora"]
            row[f"agent:{backend}"] = _mean_cell(agent, "aurora", p_agent) if agent else cell(None, p_agent,
                                                                                            note=why_a)
            if agent:
                choice = agent["agent"]["choice"]
                row[f"design:{backend}"] = f"{choice.get('rom_method')} + {choice.get('controller')}"
        row["kind"] = _kind(compare)
        rows.append(row)
    agent_columns = [c for backend in backends for c in ((f"agent:{backend}", _agent_label(backend), True),
                                                         (f"design:{backend}", "its design", False))]
    return {"id": "j_track", "title": TITLES["j_track"],
            "columns": _columns([("system", "System", False), *((k, v, True) for k, v in METHODS),
                                 *agent_columns, ("kind", "J_track reading", False)]),
            "rows": rows,
            "notes": [("Mean over the pipeline's 8 scenarios (4 nominal, 4 at ±20 % on the declared parameters), "
                      "with the 95 % bootstrap interval over the scenarios; ✗ when a scenario is unstable."),
                      ("Expert: pipelines/expert/<system>.yaml run static (the quadrotor's expert design is "
                      "AURORA's own: pipelines/quadrotor.yaml). GS, RLS-A and AURORA: the supervision modes "
                      "of pipelines/<system>.yaml (`aurora compare`)."),
                      ("AURORA, pipeline file: the supervisor on pipelines/<system>.yaml (written by people), "
                       "beside the paper's AURORA column, GPT-5's. AURORA, Central Agent (backend): the "
                       "supervisor on the design the Central Agent made from the benchmark's description "
                       "(`aurora design`), on the same plant, scenarios and supervision settings; an LLM "
                       "backend's column is there when one is configured (--backends), beside GPT-5's."),
                      ("The trajectories, references and disturbances are this project's; the paper's are not "
                      "published, so its numbers are beside ours for reading, not as a target.")],
            "commands": _commands(measurements, ("compare", "expert", "agent"))}


def _kind(compare: Mapping[str, Any] | None) -> str | None:
    """How the system's J_track is normalized: the paper's Eq. (jtrack) by ‖y_ref‖, or, for a
    regulation problem with a zero reference, by the same scenario's open loop."""
    kinds = {r["j_track_kind"] for r in (compare or {}).get("scenarios", [])}
    if not kinds:
        return None
    return ", ".join(sorted("relative to the open loop (100 % = no control)" if k == "relative_to_open_loop"
                            else "the paper's, by ‖y_ref‖" for k in kinds))


def agent_backends(measurements: Mapping[str, Measurement]) -> list[str]:
    """The Central Agent backends the bench ran (measurements ``agent-<system>-<backend>``)."""
    return sorted({name.split("-", 2)[2] for name in measurements if name.startswith("agent-")})


def _agent_label(backend: str) -> str:
    return f"AURORA, Central Agent ({backend.replace('_', '-')})"


def _methods(measurements: Mapping[str, Measurement]) -> list[tuple[str, str, str, str, str | None]]:
    """(key, label, measurement name with the system as ``{key}``, supervision mode, the paper's
    row) of every method: the expert file static, GS, RLS-A and AURORA on the pipeline file, and
    AURORA on each Central Agent backend's design (the paper's Scripted Pipeline for the
    rule-based one, GPT-5's for an LLM)."""
    methods = [("expert", "Expert (static)", "expert-{key}", "none", "expert"),
               ("gain_scheduled", "GS", "compare-{key}", "gain_scheduled", "gain_scheduled"),
               ("rls", "RLS-A", "compare-{key}", "rls", "rls"),
               ("aurora", "AURORA, pipeline file (rule-based)", "compare-{key}", "aurora", None)]
    for backend in agent_backends(measurements):
        methods.append((f"agent:{backend}", _agent_label(backend), f"agent-{{key}}-{backend}", "aurora",
                        "aurora" if backend == "rule_based" else "gpt-5"))
    return methods


def performance(selected: Sequence[Benchmark], measurements: Mapping[str, Measurement]) -> dict[str, Any]:
    rows = []
    experts = {b.key: _result(measurements, f"expert-{b.key}")[0] for b in selected}
    for key, label, name, mode, paper_row in _methods(measurements):
        paper = claims.PERFORMANCE.get(paper_row or "", {})
        successes, autonomous, gains, iterations, n = 0, 0, [], [], 0
        for b in selected:
            source, _ = _result(measurements, name.format(key=b.key))
            expert = experts[b.key]
            if source is None or expert is None:
                continue
            n += 1
            stable = source["mean"][mode]["unstable"] == 0 and not any(f["mode"] == mode for f in source["failed"])
            success = bool(stable and source["runs"][mode]["verdict"])
            successes += success
            iterations.append(source["runs"][mode].get("code_iterations", 0))
            # designed from the description with no file written by people and no fallback
            autonomous += success and key.startswith("agent:") and not source["agent"]["fallback"]
            j_e, j_m = expert["mean"]["none"]["perturbed"], source["mean"][mode]["perturbed"]
            if key != "expert" and isinstance(j_e, float) and isinstance(j_m, float) and j_e > 0:
                gains.append(100.0 * (j_e - j_m) / j_e)
        gain = sum(gains) / len(gains) if gains else None
        p_gain = paper["improvement"][0] if paper.get("improvement") else None
        rows.append({"method": label,
                     "success": cell(f"{successes}/{n}" if n else None,
                                     f"{paper['success']}/8" if paper else None, note=None if n else "not run"),
                     "improvement": cell(gain, p_gain, values=gains,
                                         note="the reference itself" if key == "expert" else None),
                     "full_autonomy": cell(f"{autonomous}/{n}" if n else None,
                                           f"{paper['full_autonomy']}/8" if paper else None),
                     "code_iterations": sum(iterations) / len(iterations) if iterations else None})
    return {"id": "performance", "title": TITLES["performance"],
            "columns": _columns([("method", "Method", False), ("success", "Success", True),
                                 ("improvement", "Improvement over the static expert (%)", True),
                                 ("full_autonomy", "Full autonomy", True),
                                 ("code_iterations", "Code Agent iterations (mean)", False)]),
            "rows": rows,
            "notes": [("Success: every scenario stable and the run's verdict passed: stable closed loop, "
                      "ε_L2 < 0.05, no constraint violated (the paper's Table 'Evaluation protocol') and "
                       "Criterion 2 met, a mean J_track below 100 %, better than a zero output (tracking) or "
                       "than no control (regulation; docs/readings.md §20)."),
                      ("Improvement: 100 (J_expert − J_method) / J_expert on the perturbed scenarios, averaged "
                      "over the systems measured, with the bootstrap interval over the systems."),
                      ("Full autonomy: a success designed from the benchmark's description by the Central Agent "
                       "(`aurora design`), with no pipeline file written by people and no fallback; the "
                       "methods on the pipeline files are 0 by construction."),
                      ("Code Agent iterations: generate → judge → revise rounds of the runs' code tasks, mean "
                       "per system; 0 where every plugin a design uses is registered (no code is generated)."),
                      ("The paper's row beside the rule-based Central Agent is its Scripted Pipeline (SP), "
                       "the hard-coded decision tree; beside an LLM backend, GPT-5's; the pipeline files have "
                       "no counterpart in the paper.")],
            "commands": _commands(measurements, ("compare", "expert", "agent"))}


def adaptation(selected: Sequence[Benchmark], measurements: Mapping[str, Measurement]) -> dict[str, Any]:
    rows = []
    for b in selected:
        eff, why = _result(measurements, f"efficiency-{b.key}")
        if eff is None:
            rows.append({"system": b.label, "eta10": cell(None, note=why)})
            continue
        defined = [r for r in eff["scenarios"] if r.get("eta") is not None]
        finals = [r["eta_final"] for r in defined if isinstance(r.get("eta_final"), (int, float))]
        k90 = [r["k90"] for r in defined if r.get("k90") is not None]
        gains = [100.0 * (r["j0"] - r["j"][-1]) / r["j0"] for r in eff["scenarios"]
                 if isinstance(r.get("j0"), (int, float)) and r["j0"] > 0 and r.get("j")
                 and isinstance(r["j"][-1], (int, float))]
        rows.append({"system": b.label, "changes": len(eff["scenarios"]), "eta_defined": len(defined),
                     "eta10": cell(sum(finals) / len(finals) if finals else None, claims.ADAPTATION["gpt-5"]["eta10"][0],
                                   values=finals, note=None if finals else "η undefined (J* ≥ J⁽⁰⁾) on every change"),
                     "k90": cell(sorted(k90)[len(k90) // 2] if k90 else None, claims.ADAPTATION["gpt-5"]["k90"][0],
                                 note=None if k90 else "η(k) > 0.9 reached on no change"),
                     "g_final": cell(sum(gains) / len(gains) if gains else None,
                                     claims.ADAPTATION["gpt-5"]["g_final"][0], values=gains),
                     "responses": sum(r.get("responses") or 0 for r in eff["scenarios"])})
    return {"id": "adaptation", "title": TITLES["adaptation"],
            "columns": _columns([("system", "System", False), ("changes", "Mid-run changes", False),
                                 ("eta_defined", "η defined on", False), ("eta10", "η(10)", True),
                                 ("k90", "k90 (median)", True), ("g_final", "G_final (%)", True),
                                 ("responses", "Responses", False)]),
            "rows": rows,
            "notes": [("AURORA (rule-based) after a mid-run change of each swept parameter "
                      "(`aurora compare --sweep --efficiency`; docs/readings.md §18): η(k) = (J⁽⁰⁾ − J⁽ᵏ⁾) / "
                      "(J⁽⁰⁾ − J*) with J* the full-order design switched at the change; the paper's column is "
                      "GPT-5's row."),
                      ("G_final = 100 (J⁽⁰⁾ − J⁽¹⁰⁾) / J⁽⁰⁾ over the changes; η(10) and G_final with the "
                      "bootstrap interval over the changes."),
                      ("The paper's GS and RLS-A rows (η(10) 0.42 and 0.65) are not measured: the efficiency "
                      "experiment budgets AURORA's supervisory cycles, which GS and RLS-A do not have.")],
            "commands": _commands(measurements, ("efficiency",))}


def dwell(selected: Sequence[Benchmark], measurements: Mapping[str, Measurement]) -> dict[str, Any]:
    rows = []
    for b in selected:
        if b.key not in DWELL_SYSTEMS:
            continue
        paper = claims.DWELL[b.key]
        faults, why = _result(measurements, f"faults-{b.key}")
        if faults is None or not faults["dwell"]["switches"]:
            note = why or "no controller switch in the fault trials"
            rows.append({"system": b.label, **{k: cell(None, paper[k], note=note)
                                               for k in ("lambda_bar", "mu", "tau_d", "T_w")}})
            continue
        d = faults["dwell"]
        rows.append({"system": b.label, "lambda_bar": cell(d["lambda_bar"], paper["lambda_bar"]),
                     "mu": cell(d["mu"], paper["mu"]), "tau_d": cell(d["tau_d"], paper["tau_d"]),
                     "T_w": cell(d["window_steps"], paper["T_w"]), "switches": d["switches"],
                     "withheld": d["withheld"],
                     "lyapunov": f"λ̄ {_g(d['baseline']['lambda_bar'])}, μ {_g(d['baseline']['mu'])}, "
                                 f"τ_d {_g(d['baseline']['tau_d'])}"})
    return {"id": "dwell", "title": TITLES["dwell"],
            "columns": _columns([("system", "System", False), ("lambda_bar", "λ̄", True), ("mu", "μ", True),
                                 ("tau_d", "τ_d (steps)", True), ("T_w", "T_w (steps)", True),
                                 ("switches", "Switches", False), ("withheld", "Withheld", False),
                                 ("lyapunov", "Under AᵀPA − P = −I", False)]),
            "rows": rows,
            "notes": [("Medians over the controller switches of the routing experiment's trials (the "
                      "deployments of responses), under the certificate the supervisor used (the tight SDP "
                      "certificate where it solved); the last column is the same switches under the Lyapunov "
                      "matrices of AᵀPA − P = −I."),
                      ("T_w is the monitoring window in control steps (W · stride), so it is not the paper's 50 "
                      "where the stride is above 1.")],
            "commands": _commands(measurements, ("faults",))}


def routing(selected: Sequence[Benchmark], measurements: Mapping[str, Measurement]) -> dict[str, Any]:
    rows = []
    for b in selected:
        if b.key not in ROUTING_SYSTEMS:
            continue
        paper = claims.ROUTING[b.key]
        faults, why = _result(measurements, f"faults-{b.key}")
        if faults is None:
            rows.append({"system": b.label, **{c: cell(None, paper[c], note=why) for c in ("C1", "C2", "C3", "overall")}})
            continue
        valid = [t for t in faults["trials"] if t["valid"] and t["category"] in ("C1", "C2", "C3")]
        row: dict[str, Any] = {"system": b.label}
        for cat in ("C1", "C2", "C3"):
            sel = [t for t in valid if t["category"] == cat]
            hits = [100.0 * t["correct"] for t in sel]
            total = sum(t["category"] == cat for t in faults["trials"])
            row[cat] = cell(sum(hits) / len(hits) if hits else None, paper[cat], values=hits,
                            note=f"{len(sel)} valid of {total}" + ("" if hits else ": nothing to score"))
        hits = [100.0 * t["correct"] for t in valid]
        row["overall"] = cell(sum(hits) / len(hits) if hits else None, paper["overall"], values=hits,
                              note=f"{len(valid)} valid trials")
        all_trials = faults["accuracy"].get("overall")
        row["all_trials"] = None if all_trials is None else round(100.0 * all_trials, 1)
        row["escalations"] = sum(faults["escalations"].values())
        rows.append(row)
    return {"id": "routing", "title": TITLES["routing"],
            "columns": _columns([("system", "System", False), ("C1", "C1", True), ("C2", "C2", True),
                                 ("C3", "C3", True), ("overall", "Overall", True),
                                 ("all_trials", "Overall, all trials", False),
                                 ("escalations", "Escalations", False)]),
            "rows": rows,
            "notes": [("`aurora faults FILE --category all`: per category seeds × magnitudes trials; a trial is "
                      "valid when its injection met the paper's protocol for its category (README, 'Fault "
                      "injection'); accuracy over the valid trials with the bootstrap interval over them, and "
                      "over all trials beside it. An escalation counts as a miss.")],
            "commands": _commands(measurements, ("faults",))}


def ablation(selected: Sequence[Benchmark], measurements: Mapping[str, Measurement]) -> dict[str, Any]:
    keys = [k for k in ABLATION_SYSTEMS if any(b.key == k for b in selected)]
    variants = (("full", "Full AURORA", "aurora"), ("single_agent", "A: single agent", None),
                ("no_routing", "B: no diagnostic routing", "retrain"),
                ("no_revision", "C: no judge revision", None), ("no_adaptation", "D: no online adaptation", "none"))
    rows = []
    for variant, label, mode in variants:
        row: dict[str, Any] = {"variant": label}
        for key in keys:
            paper = claims.ABLATION[variant][key]
            compare, why = _result(measurements, f"{'ablation' if mode == 'retrain' else 'compare'}-{key}")
            if mode is None:
                row[key] = cell(None, paper, note=OFFLINE)
            else:
                row[key] = _mean_cell(compare, mode, paper) if compare else cell(None, paper, note=why)
        rows.append(row)
    labels = {b.key: b.label for b in BENCHMARKS}
    return {"id": "ablation", "title": TITLES["ablation"],
            "columns": _columns([("variant", "Variant", False), *((k, labels[k], True) for k in keys)]),
            "rows": rows,
            "notes": [("On the paper's three ablation systems among those selected (Building, 7-DOF, steel "
                      "profile); mean J_track over the 8 scenarios. B is AURORA with every detected "
                      "degradation answered by the whole design procedure on the plant as it is "
                      "(`supervision.routing: retrain`, `aurora compare --modes retrain`); D is the static "
                      "design (supervision mode none) of the same pipeline; A and C are the Code Agent's "
                      "ablations (`aurora design --single-agent`, `aurora codegen --no-revision`), which need "
                      "an LLM.")]
            + ([] if keys else ["None of the ablation systems was selected."]),
            "commands": _commands(measurements, ("compare", "ablation"))}


def cost(selected: Sequence[Benchmark], measurements: Mapping[str, Measurement]) -> dict[str, Any]:
    rows = []
    for b in selected:
        paper = claims.COST[b.key]
        compare, _ = _result(measurements, f"compare-{b.key}")
        speed, why_s = _result(measurements, f"speedup-{b.key}")
        faults, _ = _result(measurements, f"faults-{b.key}")
        design = compare["runs"]["none"]["design_seconds"] if compare else None
        adapt = [s for t in (faults or {}).get("trials", []) for s in t.get("response_seconds", [])]
        agent, backend = _cost_agent(measurements, b.key)
        calls = tokens = agent_design = None
        calls_note = "no Central Agent run" if agent is None else None
        if agent is not None:
            totals = agent["agent"]["totals"]
            llm = backend != "rule_based"
            calls, tokens = (totals["calls"], totals["total_tokens"] / 1e3) if llm else (0, 0.0)
            calls_note = None if llm else f"rule-based: {totals['calls']} decisions, no LLM call"
            seconds = agent["runs"]["none"]["design_seconds"]
            agent_design = None if seconds is None else agent["agent"]["seconds"] + seconds
        rows.append({"system": b.label,
                     "calls": cell(calls, paper["calls"], note=calls_note),
                     "tokens": cell(tokens, paper["ktokens"]),
                     "agent_design": cell(agent_design, 60.0 * paper["design_min"],
                                          note=None if agent_design is not None else calls_note),
                     "design": design,
                     "adapt": cell(sorted(adapt)[len(adapt) // 2] if adapt else None, 60.0 * paper["adapt_min"],
                                   note=None if adapt else "no response measured (routing trials not run here)"),
                     "speedup": cell(speed["speedup"] if speed else None, paper["speedup"], note=why_s),
                     "plant_speedup": speed["plant_speedup"] if speed else None,
                     "rom": f"{speed['rom']} r = {speed['rom_order']}, {speed['controller']}" if speed else None})
    return {"id": "cost", "title": TITLES["cost"],
            "columns": _columns([("system", "System", False), ("calls", "LLM calls", True),
                                 ("tokens", "Tokens (k)", True), ("agent_design", "Design (s)", True),
                                 ("design", "Design, pipeline file (s)", False),
                                 ("adapt", "Adapt (s per response)", True),
                                 ("speedup", "ROM speedup (closed loop)", True),
                                 ("plant_speedup", "Plant-step speedup", False), ("rom", "Design", False)]),
            "rows": rows,
            "notes": [("Design: the Central Agent's description → pipeline, then the data, ROM and control "
                       "nodes' execution seconds (a cached node counts the seconds it took when computed); "
                       "the paper's minutes, GPT-5's with its LLM time, shown in seconds. LLM calls and tokens "
                       "are the Central Agent's (an LLM backend's when one is configured)."),
                      "Adapt: median graph work of one supervisory response in the routing trials.",
                      ("ROM speedup: the designed loop on the full model against the same loop on the ROM as "
                      "its own plant, first scenario (aurora_flow.bench.speedup); plant-step speedup leaves "
                      "the controller's step out.")],
            "commands": _commands(measurements, ("compare", "speedup", "faults"))}


def _cost_agent(measurements: Mapping[str, Measurement], key: str) -> tuple[dict[str, Any] | None, str | None]:
    """The Central Agent run whose cost the table shows: an LLM backend's when there is one."""
    backends = sorted(agent_backends(measurements), key=lambda b: b == "rule_based")
    for backend in backends:
        result, _ = _result(measurements, f"agent-{key}-{backend}")
        if result is not None:
            return result, backend
    return None, None


def build(table: str, selected: Sequence[Benchmark], measurements: Mapping[str, Measurement],
          reports: Mapping[str, dict[str, Any] | str]) -> dict[str, Any]:
    if table == "systems":
        return systems(selected, measurements, reports)
    return {"performance": performance, "j_track": j_track, "adaptation": adaptation, "dwell": dwell,
            "routing": routing, "ablation": ablation, "cost": cost}[table](selected, measurements)


def _columns(spec: Sequence[tuple[str, str, bool]]) -> list[dict[str, Any]]:
    return [{"key": k, "label": label, "paper": paper} for k, label, paper in spec]


def _g(value: Any) -> str:
    return "—" if value is None else f"{value:.4g}"
