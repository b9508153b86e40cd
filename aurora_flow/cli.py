"""``aurora`` command line: argument parsing and printing only; the work is in :mod:`aurora_flow.api`.

Exit codes: 0 success, 1 a run finished with failed nodes, 2 bad input (pipeline errors,
unknown plugins, broken plugin distributions). Tracebacks only with ``--debug``.
Heavy modules are imported inside the commands, so ``aurora --help`` stays fast.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from collections.abc import Sequence
from typing import Any

from aurora_flow import __version__
from aurora_flow.errors import UsageError
from aurora_flow.supervision.categories import FAULT_TRIALS, single_trials

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_CHECKS = 0, 1, 2, 3
EXIT_INTERRUPTED = 130  # 128 + SIGINT, the shell's convention


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="aurora",
        description="AURORA: autonomous reduced-order modelling and control with supervisory adaptation.",
    )
    parser.add_argument("--version", action="version", version=f"aurora-flow {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    parser.add_argument("--quiet", "-q", action="store_true", help="no progress output")
    parser.add_argument("--allow-weak-sandbox", action="store_true",
                        help="where bubblewrap is unavailable, run generated code in a weak sandbox (host filesystem "
                             "visible) instead of refusing; the result says so")
    # the global flags are accepted after the command too (`aurora run f.yaml --debug`)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    common.add_argument("--quiet", "-q", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    common.add_argument("--allow-weak-sandbox", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_subparser(common))

    p = sub.add_parser("validate", help="check a pipeline file (nothing is run or written)")
    p.add_argument("file")

    sub.add_parser("schema", help="print the JSON Schema of pipeline files")

    p = sub.add_parser("plugins", help="list registered plugins, or one plugin's params")
    p.add_argument("--json", action="store_true")
    p.add_argument("--params", metavar="NAME", help="the params of plugin NAME: type, default, description")

    p = sub.add_parser("plan", help="show the DAG: nodes, edges, fingerprints, cached/stale and why")
    p.add_argument("file")
    p.add_argument("--json", action="store_true")
    p.add_argument("--cache-dir", help="result cache (default: $AURORA_CACHE_DIR or the user cache dir)")

    p = sub.add_parser("run", help="run a pipeline")
    p.add_argument("file")
    p.add_argument("--out", required=True, help="directory for run.json, the figures and report.html")
    p.add_argument("--json", action="store_true", help="print run.json to stdout")
    p.add_argument("--cache-dir", help="result cache (default: $AURORA_CACHE_DIR or the user cache dir)")
    p.add_argument("--rerun", action="append", default=[], metavar="STAGE",
                   help="recompute STAGE (or node id) and its descendants; repeatable")
    p.add_argument("--no-cache", action="store_true", help="neither read nor write the cache")
    p.add_argument("--executor", help="serial | process | dask (or any executor plugin)")

    p = sub.add_parser("report", help="rebuild DIR/report.html from DIR/run.json and the figures beside it")
    p.add_argument("dir", help="a run's output directory (aurora run FILE --out DIR)")

    p = sub.add_parser("design", help="Central Agent: natural-language description -> pipeline YAML")
    p.add_argument("description")
    p.add_argument("--out", required=True, help="pipeline YAML to write")
    p.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    p.add_argument("--system", help="registered system plugin (default: recognized from the description)")
    p.add_argument("--own-model", metavar="FILE", help="your own linear model (.mat, .npz or a MatrixMarket "
                                                      "directory) as the system, through matrix_file; --model FILE "
                                                      "with an existing such file means the same")
    _llm_arguments(p, default_backend="rule_based")
    p.add_argument("--single-agent", action="store_true", help="ablation A: one monolithic LLM call")
    p.add_argument("--data-dir", help="benchmark data directory for building the system")
    p.add_argument("--evaluation", metavar="FILE", help="the evaluation the design must pass (reference, "
                                                        "scenarios, duration): a YAML file holding that section, "
                                                        "or a pipeline file whose evaluation section it is")

    p = sub.add_parser("codegen", help="Code Agent: generate, judge (sandboxed) and revise a plugin module")
    p.add_argument("kind", choices=["system", "excitation", "rom_method", "controller"])
    p.add_argument("name", help="the plugin's registered name")
    p.add_argument("requirement", help="what the plugin must do")
    p.add_argument("--out", required=True, help="directory for the module (by content hash) and codegen.json")
    _llm_arguments(p, default_backend="litellm")
    p.add_argument("--max-iterations", type=int, default=4)
    p.add_argument("--no-revision", action="store_true", help="ablation C: no judge-revision loop")
    p.add_argument("--single-agent", action="store_true",
                   help="ablation A: one monolithic call writes and self-checks the module (judged once, no revision)")

    p = sub.add_parser("faults", help="fault-injection routing experiment (supervision, paper Sec. 5)")
    p.add_argument("file")
    p.add_argument("--category", default="all", choices=[*FAULT_TRIALS, "all"],
                   help="fault trial: " + "; ".join(f"{name} injects {' + '.join(cats)}"
                                                    for name, cats in FAULT_TRIALS.items()))
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--magnitudes", type=int, default=2)
    p.add_argument("--sweep", action="store_true", help="threshold sweep ρ_hi ∈ {0.10, 0.15, 0.20}, θ_thr ∈ {10, 15, 20}°")
    p.add_argument("--option", action="append", default=[], metavar="KEY=JSON",
                   help="fault option (post_windows, settle_time_constants, ramp_per_window, ramp_every, parameter)")
    p.add_argument("--json", action="store_true")
    p.add_argument("--out", help="directory for faults.json and one supervision-<category>.png per category")
    p.add_argument("--cache-dir")
    p.add_argument("--no-cache", action="store_true")
    p.add_argument("--executor", help="serial | process | dask (or any executor plugin)")

    p = sub.add_parser("compare", help="J_track per scenario: static expert, GS, RLS-A and AURORA side by side")
    p.add_argument("file")
    p.add_argument("--modes", default=ALL_MODES, help="comma-separated supervision modes (none = the static expert "
                                                      "design; retrain = AURORA without diagnostic routing, the "
                                                      "paper's Ablation B; --efficiency compares the static design "
                                                      "with AURORA)")
    p.add_argument("--sweep", action="store_true",
                   help="the robustness curve: J_track after a mid-run change of each declared parameter by each "
                        "--sizes factor and its inverse, and a 40 %% actuator-gain loss")
    p.add_argument("--sizes", default="1.2,1.5,2,3,5", help="--sweep: comma-separated change sizes s (and 1/s)")
    p.add_argument("--parameters", help="--sweep: comma-separated declared parameters to change (default: all)")
    p.add_argument("--efficiency", action="store_true",
                   help="online adaptation efficiency of the mid-run change scenarios (with --sweep: of the "
                        "robustness curve's): J after k = 0 … --cycles supervisory cycles against J* of the "
                        "full-order designs switched at the change, η(k), k90")
    p.add_argument("--cycles", type=int, default=10, help="--efficiency: supervisory cycles k (η(k) up to this)")
    p.add_argument("--out", help="--sweep: robustness.json and robustness.png; --efficiency: efficiency.json and "
                                 "efficiency.png")
    p.add_argument("--json", action="store_true")
    p.add_argument("--cache-dir")
    p.add_argument("--no-cache", action="store_true")
    p.add_argument("--executor", help="serial | process | dask (or any executor plugin)")

    p = sub.add_parser("bench", help="the paper's tables and figures regenerated beside its numbers: "
                                     "DIR/report.html, DIR/results.json")
    p.add_argument("--out", required=True, help="directory for report.html, results.json and the figures")
    p.add_argument("--systems", help="comma-separated benchmarks (cdplayer, building, iss1r, iss12a, steel_profile, "
                                     "panda, tiago, quadrotor; default: all eight, or the small ones with --quick)")
    p.add_argument("--tables", help="comma-separated tables (systems, performance, j_track, adaptation, dwell, "
                                    "routing, ablation, cost; default: all)")
    p.add_argument("--seeds", type=int, help="fault-trial seeds (default 5, --quick 1)")
    p.add_argument("--quick", action="store_true", help="one seed and magnitude, one swept parameter, the small "
                                                        "systems: minutes instead of hours")
    p.add_argument("--pipelines", default="pipelines", help="the directory of the benchmarks' pipeline files "
                                                            "(with expert/)")
    p.add_argument("--backends", default="rule_based",
                   help="comma-separated llm_backend plugins whose Central Agent designs each benchmark from its "
                        "description (one column each; e.g. rule_based,litellm; none: no Central Agent column)")
    p.add_argument("--model", help="model of the litellm backend (e.g. openai/gpt-4o)")
    p.add_argument("--api-base", help="server URL of the litellm backend (local Ollama / vLLM)")
    p.add_argument("--llm-param", action="append", default=[], metavar="KEY=JSON",
                   help="another param of the LLM backends (e.g. transcript=\"run.jsonl\" for replay)")
    p.add_argument("--cache-dir")
    p.add_argument("--executor", help="serial | process (default) | dask")

    p = sub.add_parser("cache", help="inspect or clear the result cache")
    p.add_argument("action", choices=["info", "clear"])
    p.add_argument("--cache-dir")
    p.add_argument("--json", action="store_true")
    return parser


#: ``aurora compare``'s default --modes
ALL_MODES = "none,gain_scheduled,rls,aurora"


def _subparser(common: argparse.ArgumentParser) -> type[argparse.ArgumentParser]:
    class SubParser(argparse.ArgumentParser):
        def __init__(self, **kwargs: Any) -> None:
            super().__init__(parents=[common], **kwargs)

    return SubParser


def _llm_arguments(p: argparse.ArgumentParser, default_backend: str) -> None:
    p.add_argument("--backend", default=default_backend, help="llm_backend plugin (rule_based, litellm, replay)")
    p.add_argument("--model", help="model for the litellm backend (e.g. openai/gpt-4o, ollama/llama3)")
    p.add_argument("--api-base", help="server URL for the litellm backend (local Ollama / vLLM)")
    p.add_argument("--llm-param", action="append", default=[], metavar="KEY=JSON",
                   help="another backend param (e.g. temperature=0.2, transcript=\"run.jsonl\" for replay)")
    p.add_argument("--no-fallback", action="store_true", help="an unreachable LLM or one whose reply stays invalid "
                                                              "is an error (default: the rule-based tree answers)")
    p.add_argument("--transcript", help="write every LLM exchange to this JSON-lines file (replayable)")
    p.add_argument("--cache-dir", help="LLM reply cache (default: $AURORA_CACHE_DIR or the user cache dir)")
    p.add_argument("--json", action="store_true", help="print the result record as JSON")


def _key_values(items: Sequence[str]) -> dict[str, Any]:
    """KEY=JSON options as a dict (a value that is not JSON is taken as a string)."""
    params: dict[str, Any] = {}
    for item in items:
        key, _, raw = item.partition("=")
        try:
            params[key] = json.loads(raw)
        except json.JSONDecodeError:
            params[key] = raw
    return params


def _llm_params(args: argparse.Namespace) -> dict[str, Any]:
    params = _key_values(args.llm_param)
    if args.model:
        params["model"] = args.model
    if args.api_base:
        params["api_base"] = args.api_base
    if args.no_fallback:
        from aurora_flow.registry import default_registry

        if "fallback" not in default_registry().get("llm_backend", args.backend).Params.model_fields:
            raise UsageError(f"--no-fallback: backend {args.backend!r} has no fallback to turn off")
        params["fallback"] = "none"
    return params


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    args.argv = list(sys.argv[1:] if argv is None else argv)  # the command line, as results record it
    if args.allow_weak_sandbox:  # an environment variable, so the pipeline's worker processes see it too
        os.environ["AURORA_ALLOW_WEAK_SANDBOX"] = "1"
    try:
        code = _COMMANDS[args.command](args)
        sys.stdout.flush()  # inside the try: a reader that left is met here, not at exit
        return code
    except BrokenPipeError:  # the reader left (`aurora schema | head`): stop writing, quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except KeyboardInterrupt:  # every finished node is already in the cache
        print("\ninterrupted; the nodes that finished are cached; re-run the same command to resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:  # noqa: BLE001 - classified below
        return _report_error(exc, args.debug)


def _report_error(exc: Exception, debug: bool) -> int:
    from aurora_flow.registry import RegistryError, UnknownPluginError
    from aurora_flow.spec import SpecError

    if debug:
        import traceback

        traceback.print_exception(exc, file=sys.stderr)
    if isinstance(exc, SpecError):
        for issue in exc.issues:
            print(f"error: {issue}", file=sys.stderr)
        return EXIT_USAGE
    if isinstance(exc, (RegistryError, UnknownPluginError, KeyError, FileNotFoundError, UsageError)):
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    print(f"error: {type(exc).__name__}: {exc}", file=sys.stderr)
    if not debug:
        print("(run with --debug for the traceback)", file=sys.stderr)
    return EXIT_FAILED


def _print_json(data: Any) -> None:
    print(json.dumps(data, indent=2, allow_nan=False, default=str))


# --------------------------------------------------------------------------- commands


def _validate(args: argparse.Namespace) -> int:
    from aurora_flow import api

    pipeline = api.validate(args.file)
    for note in pipeline.notes:
        print(f"note: {note}", file=sys.stderr)
    print(f"{args.file}: valid pipeline {pipeline.spec.name!r}")
    return EXIT_OK


def _schema(args: argparse.Namespace) -> int:
    from aurora_flow import api

    _print_json(api.json_schema())
    return EXIT_OK


def _plugins(args: argparse.Namespace) -> int:
    from aurora_flow import api

    if args.params:
        return _plugin_params(args.params, as_json=args.json)
    table = api.plugin_table()
    if args.json:
        _print_json(table)
        return EXIT_OK
    widths = {k: max(len(k), *(len(row[k]) for row in table)) for k in ("kind", "name", "version", "distribution")}
    header = "  ".join(k.upper().ljust(widths[k]) for k in widths) + "  MODULE"
    print(header)
    for row in table:
        print("  ".join(row[k].ljust(widths[k]) for k in widths) + f"  {row['module']}")
    return EXIT_OK


def _plugin_params(name: str, as_json: bool) -> int:
    from aurora_flow import api

    found = api.plugin_params(name)
    if as_json:
        _print_json(found)
        return EXIT_OK
    for plugin in found:
        print(f"{plugin['kind']} {plugin['name']}:")
        rows = [(f["name"], f["type"], "required" if f["required"] else json.dumps(f["default"], default=str),
                 f["description"]) for f in plugin["fields"]]
        widths = [max([len(h)] + [len(r[i]) for r in rows]) for i, h in enumerate(("NAME", "TYPE", "DEFAULT"))]
        print("  " + "  ".join(h.ljust(w) for h, w in zip(("NAME", "TYPE", "DEFAULT"), widths)) + "  DESCRIPTION")
        for row in rows:
            print("  " + "  ".join(c.ljust(w) for c, w in zip(row[:3], widths)) + f"  {row[3]}")
        if not rows:
            print("  (no params)")
    return EXIT_OK


def _plan(args: argparse.Namespace) -> int:
    from aurora_flow import api

    assembly, entries = api.plan(args.file, cache_dir=args.cache_dir)
    edges = [{"from": u, "to": v, "input": d["input"]} for u, v, d in assembly.graph.edges(data=True)]
    if args.json:
        _print_json({"pipeline": assembly.pipeline.spec.name, "nodes": [e.to_dict() for e in entries], "edges": edges})
        return EXIT_OK
    id_width = max(len(e.id) for e in entries)
    plugin_width = max(len(e.plugin or "-") for e in entries)
    for e in entries:
        cause = f" ({', '.join(e.cause)} changed)" if e.cause else ""
        deps = f" <- {', '.join(e.upstream)}" if e.upstream else ""
        print(f"{e.id:<{id_width}}  {e.plugin or '-':<{plugin_width}}  {e.fingerprint.digest[:12]}  {e.status}{cause}{deps}")
    return EXIT_OK


def _run(args: argparse.Namespace) -> int:
    from aurora_flow import api

    with _progress(quiet=args.quiet) as hook:
        outcome = api.run(args.file, out=args.out, cache_dir=args.cache_dir, no_cache=args.no_cache,
                          rerun=args.rerun, executor=args.executor, progress=hook)
    result = outcome.result
    if args.json:
        _print_json(result)
    elif not args.quiet:
        _print_summary(result, args.out)
    for node in result["nodes"]:
        if node["status"] == "failed":
            print(f"error: node {node['id']} failed: {node.get('error', '').splitlines()[0]}", file=sys.stderr)
    if not outcome.ok:
        return EXIT_FAILED
    return EXIT_CHECKS if failing(result["verdict"], result["evaluation"]["scenarios"]) else EXIT_OK


def failing(judged: dict[str, Any], scenarios: list[dict[str, Any]]) -> bool:
    """Exit 3: a failed check the pipeline did not accept (``enforce: false``), an unstable
    scenario, a violated input constraint or a loop that does not perform (Criterion 2)."""
    criteria = judged["criteria"]
    return bool(judged["failed_checks"]) or not criteria["constraints"] or not criteria["performs"] or \
        not all(s.get("stable", False) for s in scenarios)


def _percent(value: Any) -> str:
    """A J_track figure as people read it: 4 significant digits and its unit."""
    return f"{value:.4g} %" if isinstance(value, (int, float)) else str(value)


def _print_summary(result: dict[str, Any], out: str) -> None:
    width = max([28] + [len(node["id"]) + 1 for node in result["nodes"]])
    for node in result["nodes"]:
        print(f"{node['id']:<{width}} {node['status']:<9} {node['seconds']:8.3f} s")
    evaluation = result.get("evaluation") or {}
    for sc in evaluation.get("scenarios", []):
        kind = " (relative to the open loop)" if sc.get("j_track_kind") == "relative_to_open_loop" else ""
        star = ""
        if "j_star" in sc:
            ratio = "—" if sc["j_ratio"] is None else f"{sc['j_ratio']:.3f}"
            star = f"   J* = {_percent(sc['j_star'])}, J/J* = {ratio}"
        print(f"  J_track[{sc['name']}] = {_percent(sc['j_track'])}{kind}{star}")
        if (sc.get("supervision") or {}).get("warning"):
            print(f"    warning: {sc['supervision']['warning']}")
    if evaluation.get("j_track_mean") is not None:
        star = ""
        if "j_star_mean" in evaluation:
            ratio = "—" if evaluation["j_ratio"] is None else f"{evaluation['j_ratio']:.3f}"
            star = f"   J* mean = {_percent(evaluation['j_star_mean'])}, J/J* = {ratio}"
        print(f"  J_track mean = {_percent(evaluation['j_track_mean'])}{star}")
    loop = result.get("design_loop")
    if loop:
        for step in loop["iterations"][1:]:
            change = step["change"]
            what = "stop" if change is None else f"{change['node']}.{change['parameter']} {change['from']:g} → {change['to']:g}"
            verdict = "" if change is None else ("  kept" if step["accepted"] else "  rejected")
            score = "" if change is None else (f"  J = {_percent(step['j_track'])}" if "j_track" in step
                                                else f"  invalid: {step.get('error', '')}")
            print(f"  design loop {step['iteration']}: {what}{score}{verdict}  ({step['diagnosis']})")
        eta = "—" if loop["eta_final"] is None else f"{loop['eta_final']:.3f}"
        print(f"  design loop: J {_percent(loop['j0'])} → {_percent(loop['j_final'])}, η = {eta}, k90 = {loop['k90']}")
        print(f"wrote {os.path.join(out, 'design.yaml')}")
    _print_verdict(result.get("verdict"))
    print(f"wrote {os.path.join(out, 'run.json')} and {os.path.join(out, 'report.html')}")


def _print_verdict(judged: dict[str, Any] | None) -> None:
    """The failed checks (name, value, threshold, meaning) and the success criterion's verdict."""
    from aurora_flow.verdict import passed_summary

    if judged is None:
        return
    for title, entries in (("failed checks", judged["failed_checks"]),
                           ("failed checks accepted (enforce: false in the pipeline)", judged["accepted"])):
        if entries:
            print(f"  {title}:")
        for c in entries:
            value = _number(c["value"])
            print(f"    {c['stage']}: {c['name']} = {value} (required {c['comparison']} {_number(c['threshold'])}): "
                  f"{c['meaning']}")
    if judged["passed"]:
        print(f"  verdict: passed ({passed_summary(judged)})")
    else:
        print(f"  verdict: FAILED — {'; '.join(judged['reasons'])}")


def _number(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, (int, float)) else str(value)


def _bytes(n: int) -> str:
    value, unit = float(n), "B"
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            break
        value /= 1024
    return f"{value:.4g} {unit}"


def stage_of(node_id: str) -> str:
    """The stage a node id belongs to: ``evaluation[nominal-1]`` → ``evaluation``."""
    return node_id.split("[", 1)[0]


class _progress:
    """Rich progress on a terminal, one bar per stage (its nodes done of planned, elapsed time,
    ETA) naming the node running now; silent with --quiet or without a TTY."""

    def __init__(self, quiet: bool) -> None:
        self.enabled = not quiet and sys.stderr.isatty()
        self._bar: Any = None

    def __enter__(self):
        if not self.enabled:
            return None
        from rich.markup import escape
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self._bar = bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                   TimeElapsedColumn(), TimeRemainingColumn(), transient=True)
        bar.start()
        tasks: dict[str, Any] = {}
        running: dict[str, list[str]] = {}

        def describe(stage: str) -> str:
            names = running.get(stage) or []
            now = f" · running {names[0]}" + (f" +{len(names) - 1}" if len(names) > 1 else "") if names else ""
            return escape(f"{stage:<12}{now}")  # node ids such as evaluation[nominal-1] are rich markup unless escaped

        def hook(event: str, node_id: str, done: int, total: int) -> None:
            stage = stage_of(node_id)
            if stage not in tasks:
                tasks[stage] = bar.add_task(describe(stage), total=0, start=False)
            task = tasks[stage]
            if event == "planned":
                bar.update(task, total=bar.tasks[task].total + 1)
                return
            bar.start_task(task)  # elapsed time and ETA count from the stage's first node
            names = running.setdefault(stage, [])
            if event == "running":
                names.append(node_id)
            else:
                if node_id in names:
                    names.remove(node_id)
                bar.advance(task)
            bar.update(task, description=describe(stage))

        return hook

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.stop()


def _report(args: argparse.Namespace) -> int:
    from aurora_flow import api

    print(f"wrote {api.report(args.dir)}")
    return EXIT_OK


def _cache(args: argparse.Namespace) -> int:
    from aurora_flow import api

    if args.action == "info":
        info = api.cache_info(args.cache_dir)
        if args.json:
            _print_json(info)
        else:
            print(f"directory: {info['directory']}\nentries:   {info['entries']}\n"
                  f"size:      {_bytes(info['size_bytes'])} of {_bytes(info['max_size_bytes'])} "
                  "(least recently used entries are evicted beyond it; cache.max_size)")
            if info["pipelines"]:
                width = max(len(name) for name in info["pipelines"])
                print("by pipeline (its latest run's nodes still stored):")
                for name, row in info["pipelines"].items():
                    print(f"  {name:<{width}}  {row['stored']:>3}/{row['nodes']:<3} nodes  {_bytes(row['bytes']):>10}")
            width = max([0] + [len(node) for node in info["nodes"]])
            print("entries by node:")
            for node, count in info["nodes"].items():
                print(f"  {node:<{width}}  {count}")
        return EXIT_OK
    removed = api.cache_clear(args.cache_dir)
    print(f"removed {removed} entries")
    return EXIT_OK


def _is_model_file(path: Any) -> bool:
    """An existing .mat / .npz file or directory: what ``matrix_file`` reads."""
    return path.is_dir() or (path.is_file() and path.suffix.lower() in (".mat", ".npz", ".mtx"))


def _design(args: argparse.Namespace) -> int:
    from pathlib import Path

    from aurora_flow.cache import default_cache_dir
    from aurora_flow.design import design
    from aurora_flow.pipeline import load_evaluation_section

    if Path(args.out).exists() and not args.force:
        print(f"error: {args.out} exists; choose another --out or add --force to overwrite it", file=sys.stderr)
        return EXIT_USAGE
    if args.model and args.own_model is None and _is_model_file(Path(args.model)):
        args.own_model, args.model = args.model, None  # `--model mine.mat`: a model file, not an LLM's name
    evaluation = None if args.evaluation is None else load_evaluation_section(args.evaluation)
    result = design(args.description, system=args.system, backend=args.backend, llm_params=_llm_params(args),
                    single_agent=args.single_agent, cache_dir=args.cache_dir or default_cache_dir(),
                    transcript=args.transcript, data_dir=args.data_dir, model=args.own_model, evaluation=evaluation)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(result.yaml_text, encoding="utf-8")
    if args.json:
        _print_json(result.to_dict())
    elif not args.quiet:
        c = result.choice
        print(f"system {result.profile.system}: rom {c.rom_method}, controller {c.controller}, excitation {c.excitation}"
              + (f" (fallback: {result.fallback})" if result.fallback else ""))
        print(f"wrote {args.out}")
    return EXIT_OK


def _codegen(args: argparse.Namespace) -> int:
    from pathlib import Path

    from aurora_flow.cache import default_cache_dir
    from aurora_flow.code_agent import CodeTask, run_code_agent
    from aurora_flow.llm import LLMCache, LLMClient, Transcript
    from aurora_flow.registry import default_registry

    plugin = default_registry().get("llm_backend", args.backend)
    params = plugin.Params.model_validate(_llm_params(args))
    client = LLMClient(plugin, params, LLMCache(args.cache_dir or default_cache_dir()),
                       Transcript(args.transcript) if args.transcript else None)
    task = CodeTask(kind=args.kind, name=args.name, requirement=args.requirement)
    try:
        result = run_code_agent(task, client, max_iterations=args.max_iterations, judge_revision=not args.no_revision,
                                single_agent=args.single_agent, store_dir=args.out)
    finally:
        client.close()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "codegen.json").write_text(json.dumps(result.to_dict(), indent=2, default=str) + "\n", encoding="utf-8")
    if args.json:
        _print_json(result.to_dict())
    elif not args.quiet:
        for it in result.iterations:
            print(f"iteration {it.index} ({it.phase}): {'passed' if it.passed else 'failed ' + ', '.join(it.failed_checks)}")
        isolation = next((it.isolation for it in reversed(result.iterations) if it.isolation), "")
        if result.ok:
            print(f"validated: {result.module_path} (sandbox: {isolation})")
        else:
            print(f"not validated after {len(result.iterations)} iteration(s) (sandbox: {isolation or 'none ran'})")
    return EXIT_OK if result.ok else EXIT_FAILED


def _faults(args: argparse.Namespace) -> int:
    from aurora_flow import api

    options: dict[str, Any] = {}
    for item in args.option:
        key, _, raw = item.partition("=")
        try:
            options[key] = json.loads(raw)
        except json.JSONDecodeError:
            options[key] = raw
    cats = list(api.FAULT_CATEGORIES) if args.category == "all" else [args.category]
    kw = dict(seeds=args.seeds, magnitudes=args.magnitudes, options=options, cache_dir=args.cache_dir,
              no_cache=args.no_cache, executor=args.executor)
    with _progress(quiet=args.quiet) as hook:
        result = api.faults(args.file, categories=cats, progress=hook, out=args.out, **kw)
        if args.sweep:
            result["sweep"] = api.threshold_sweep(args.file, categories=[c for c in cats if c in single_trials("rom_inadequate")] or cats,
                                                  progress=hook, **kw)
    if args.json:
        _print_json(result)
        return EXIT_OK
    for t in result["trials"]:
        mark = "ok " if t["correct"] else "MISS"
        rec = f"recovered after {t['recovery_windows']} windows" if t["recovered"] else "not recovered"
        ramp = t.get("ramp") or {}
        left = (f" (the drift left span Φ: θ {ramp['theta_deg']:.0f}°)"
                if ramp.get("in_span") is False and ramp.get("theta_deg") is not None else "")
        shift = t.get("reference_shift")
        shifted = f" (reference shifted at {shift['omega']:.3g} rad/s)" if shift else ""
        invalid = "" if t["valid"] else f" [invalid: {t['invalid_reason']}]"
        print(f"{mark} {t['id']:<28} truth {t['truth']:<4} predicted {t['predicted']:<13} {rec}{left}{shifted}{invalid}")
    for f in result["failed"]:
        print(f"FAILED {f['id']}: {f['error']}")
    val = result["valid"]
    print("accuracy on valid trials: " + ("  ".join(f"{k} {100 * v:.0f} %" for k, v in val["accuracy"].items()
                                                    if v is not None) or "—")
          + "  (valid: " + "  ".join(f"{k} {n}/{sum(t['category'] == k for t in result['trials'])}"
                                     for k, n in val["trials"].items() if any(t["category"] == k for t in result["trials"]))
          + ")")
    acc = result["accuracy"]
    print("accuracy on all trials: " + "  ".join(f"{k} {100 * v:.0f} %" for k, v in acc.items() if v is not None))
    esc = {k: n for k, n in result["escalations"].items() if n}
    if esc:
        print("escalated (counted as misses): " + "  ".join(f"{k} {n}" for k, n in esc.items()))
    deg = result["degraded"]
    print("trials that degraded the loop (ē_w > τ): " + "  ".join(f"{k} {n}" for k, n in deg["trials"].items() if n)
          + "; accuracy on them: " + ("  ".join(f"{k} {100 * v:.0f} %" for k, v in deg["accuracy"].items() if v is not None)
                                      or "—"))
    c2 = result.get("c2_in_span")
    if c2:
        acc2 = "—" if c2["accuracy"] is None else f"{100 * c2['accuracy']:.0f} %"
        print(f"C2 trials whose drift stayed in span Φ (probe θ_prin ≤ θ_thr): {c2['in_span']}/{c2['trials']}, "
              f"accuracy on them {acc2}")
    r = result["recovery"]
    print(f"recovery: {r['recovered']}/{r['routed']} correctly routed trials (median {r['median_windows']} windows)")
    d = result["dwell"]
    if d["switches"]:
        print(f"dwell: λ̄ {d['lambda_bar']:.4g}  μ {d['mu']:.4g}  τ_d {d['tau_d']:.4g}  ({d['steps']} steps), "
              f"T_w {d['window_steps']} steps, {d['switches']} switches, {d['withheld']} withheld; "
              f"certificates {d['certificates']}")
        b = d["baseline"]
        if b["mu"] is not None:
            print(f"  with AᵀPA − P = −I: λ̄ {b['lambda_bar']:.4g}  μ {b['mu']:.4g}  τ_d {b['tau_d']:.4g}  "
                  f"({b['steps']} steps)")
    for row in result.get("sweep", []):
        print(f"sweep {row['parameter']} = {row['value']}: overall {row['accuracy'].get('overall')}")
    return EXIT_OK


def _compare(args: argparse.Namespace) -> int:
    from aurora_flow import api

    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    if args.parameters is not None and not args.sweep:
        raise UsageError("--parameters belongs to --sweep (it chooses the robustness curve's parameters)")
    if args.efficiency:
        if args.modes != ALL_MODES:
            raise UsageError("--modes does not apply to --efficiency: it measures AURORA against the static design")
        return _efficiency(args)
    if args.sweep:
        return _robustness(args, modes)
    if args.out:
        raise UsageError("--out belongs to --sweep or --efficiency (a plain comparison prints its table)")
    with _progress(quiet=args.quiet) as hook:
        result = api.compare(args.file, modes=modes, cache_dir=args.cache_dir, no_cache=args.no_cache,
                             executor=args.executor, progress=hook)
    if args.json:
        _print_json(result)
        return EXIT_OK if not result["failed"] else EXIT_FAILED
    names = {"none": "expert", "gain_scheduled": "GS", "rls": "RLS-A", "aurora": "AURORA", "retrain": "B: retrain",
             "j_star": "J*"}
    modes = [*modes, "j_star"] if "j_star" in result["mean"] else modes

    def cell(entry: dict[str, Any] | None) -> str:
        if entry is None:
            return "—"
        j = entry["j_track"]
        text = f"{j:.3g} %" if isinstance(j, float) else str(j)
        return text if entry["stable"] else text + " (unstable)"

    print(f"{'scenario':<18}" + "".join(f"{names.get(m, m):>16}" for m in modes))
    for row in result["scenarios"]:
        print(f"{row['name']:<18}" + "".join(f"{cell(row.get(m)):>16}" for m in modes))
    for key in ("nominal", "perturbed", "all"):
        vals = [result["mean"][m][key] for m in modes]
        print(f"{'mean ' + key:<18}" + "".join(f"{('—' if v is None else f'{v:.3g} %'):>16}" for v in vals))
    if any(result["mean"][m]["unstable"] for m in modes):  # the paper's ✗, and how far the method got
        def marked(mean: dict[str, Any]) -> str:
            rest = mean["stable_mean"]
            return "" if not mean["unstable"] else f"✗ {mean['unstable']}" + ("" if rest is None else f"; {rest:.3g} %")
        print(f"{'unstable; others':<18}" + "".join(f"{marked(result['mean'][m]):>16}" for m in modes))
    if "aurora" in modes:
        print(f"τ: {result['tau']}")
    for f in result["failed"]:
        print(f"FAILED {f['mode']}: {f['error']}")
    for w in result["warnings"]:
        print(f"warning: {names.get(w['mode'], w['mode'])} [{w['scenario']}]: {w['warning']}")
    return EXIT_OK if not result["failed"] else EXIT_FAILED


def _number_cell(v: Any) -> str:
    """A table cell: 3 significant digits, "—" for a missing value."""
    return "—" if v is None else (f"{v:.3g}" if isinstance(v, float) else str(v))


def _names(text: str | None, option: str = "--parameters", example: str = "mass,damping") -> list[str] | None:
    """A comma-separated list of names, or None when the option was not given."""
    if text is None:
        return None
    names = [v.strip() for v in text.split(",") if v.strip()]
    if not names:
        raise UsageError(f"{option} {text!r}: expected comma-separated names, e.g. {example}")
    return names


def _sizes(text: str) -> list[float]:
    try:
        sizes = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise UsageError(f"--sizes {text!r}: expected comma-separated numbers, e.g. 1.2,1.5,2") from None
    if not sizes or any(not v > 0 for v in sizes):
        raise UsageError(f"--sizes {text!r}: every size must be > 0")
    return sizes


def _robustness(args: argparse.Namespace, modes: list[str]) -> int:
    from aurora_flow import api
    from aurora_flow.plots import MODE_LABELS

    sizes = _sizes(args.sizes)
    with _progress(quiet=args.quiet) as hook:
        result = api.robustness_curve(args.file, sizes=sizes, parameters=_names(args.parameters), modes=modes,
                                      out=args.out, cache_dir=args.cache_dir,
                                      no_cache=args.no_cache, executor=args.executor, progress=hook)
    if args.json:
        _print_json(result)
        return EXIT_OK if not result["failed"] else EXIT_FAILED
    print(f"{result['pipeline']}: change at {result['change_at']:.4g} s (τ = {result['tau']:.3g}, "
          f"{result['tau_source']}), J_track [%] from the change on")
    print(f"{'parameter':<16}{'θ/θ₀':>8}" + "".join(f"{MODE_LABELS.get(m, m):>10}" for m in modes) + "   crossed τ")

    for row in result["rows"]:
        mark = {True: "yes", False: "no", None: "—"}[row["crossed"]]
        cells = "".join(f"{_number_cell(row.get(m)):>10}" for m in modes)
        print(f"{row['parameter']:<16}{row['scale']:>8.3g}{cells}   {mark}")
    for parameter, points in result["crossing"].items():
        up, down = points["up"], points["down"]
        print(f"crossing point {parameter}: up {_number_cell(up)}, down {_number_cell(down)}")
    g = result["goals"]
    print(f"AURORA worse than static by > 1 %: {len(g['aurora_worse_than_static'])} of {g['points']} "
          f"{g['aurora_worse_than_static'] or ''}".rstrip())
    print(f"where τ was crossed ({g['crossed']}): AURORA better than static {g['better_than_static_where_crossed']}, "
          f"than RLS-A {g['better_than_rls_where_crossed']}")
    for f in result["failed"]:
        print(f"FAILED {f['mode']}: {f['error']}")
    if args.out:
        print(f"wrote {os.path.join(args.out, api.ROBUSTNESS_JSON)} and {api.ROBUSTNESS_PNG}")
    return EXIT_OK if not result["failed"] else EXIT_FAILED


def _efficiency(args: argparse.Namespace) -> int:
    from aurora_flow import api

    if args.cycles < 1:
        raise UsageError(f"--cycles {args.cycles}: must be ≥ 1")
    sizes = _sizes(args.sizes) if args.sweep else None
    with _progress(quiet=args.quiet) as hook:
        result = api.adaptation_efficiency(args.file, cycles=args.cycles, sweep_sizes=sizes,
                                           sweep_parameters=_names(args.parameters), out=args.out,
                                           cache_dir=args.cache_dir, no_cache=args.no_cache, executor=args.executor,
                                           progress=hook)
    if args.json:
        _print_json(result)
        return EXIT_OK if not result["failed"] else EXIT_FAILED

    n = result["cycles"]
    print(f"{result['pipeline']}: J_track [%] from the change on; J⁽ᵏ⁾ after at most k supervisory cycles")
    print(f"{'scenario':<20} {'J(0)':>9} {f'J({n})':>9} {'J*':>9} {'cycles':>6} {f'η({n})':>9} {'k90':>4} "
          f"{'J* settled':>10} {'own, settled':>12}")
    c = _number_cell
    for r in result["scenarios"]:
        print(f"{r['name']:<20} {c(r['j0']):>9} {c(r['j'][-1]):>9} {c(r['j_star']):>9} {r['responses']:>6} "
              f"{c(r['eta_final']):>9} {c(r['k90']):>4} {c(r['j_star_settled']):>10} {c(r['j_redesigned']):>12}")
    print("J*: the full-order designs at θ₀ and θ, switched at the change; settled: the changed plant from the "
          "start under the full-order design and under the pipeline's own procedure")
    s = result["summary"]
    print(f"η defined on {s['eta_defined']} of {s['scenarios']} scenarios (J* < J(0)); mean η({n}) "
          f"{c(s['eta_final_mean'])}; k90 reached on {s['reached_90']}")
    for f in result["failed"]:
        print(f"FAILED {f['run']}: {f['error']}")
    if args.out:
        print(f"wrote {os.path.join(args.out, api.EFFICIENCY_JSON)} and {api.EFFICIENCY_PNG}")
    return EXIT_OK if not result["failed"] else EXIT_FAILED


def _bench(args: argparse.Namespace) -> int:
    from aurora_flow.bench.run import bench

    if args.seeds is not None and args.seeds < 1:
        raise UsageError(f"--seeds {args.seeds}: must be ≥ 1")
    llm = {**_key_values(args.llm_param), **({"model": args.model} if args.model else {}),
           **({"api_base": args.api_base} if args.api_base else {})}
    backends = _names(args.backends, "--backends", "rule_based,litellm") or []
    agents = {} if backends == ["none"] else {b: ({} if b == "rule_based" else llm) for b in backends}
    results = bench(args.out, systems=args.systems, table_names=_names(args.tables, "--tables", "j_track,routing"),
                    seeds=args.seeds, quick=args.quick, pipelines=args.pipelines, cache_dir=args.cache_dir,
                    executor=args.executor, command="aurora " + shlex.join(args.argv), agents=agents,
                    say=None if not args.quiet else (lambda text: None))
    failed = [m for m in results["measurements"] if m["error"]]
    for m in failed:
        print(f"FAILED {m['name']}: {m['error']}", file=sys.stderr)
    print(f"wrote {os.path.join(args.out, 'report.html')} and results.json")
    return EXIT_OK if not failed else EXIT_FAILED


_COMMANDS = {
    "validate": _validate,
    "schema": _schema,
    "plugins": _plugins,
    "plan": _plan,
    "run": _run,
    "cache": _cache,
    "report": _report,
    "faults": _faults,
    "compare": _compare,
    "bench": _bench,
    "design": _design,
    "codegen": _codegen,
}


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
