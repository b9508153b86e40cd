"""Loading a pipeline: YAML → :class:`~aurora_flow.spec.PipelineSpec` → plugins with validated params.

Two passes, both reporting every problem with file, line, column and field path:

1. the YAML is parsed safely (:mod:`aurora_flow.yamlsource`) and validated against the spec;
2. each ``plugin:`` is looked up in the registry (unknown names list the registered ones with
   a did-you-mean) and its ``params:`` are validated against that plugin's own ``Params``.
   A name declared in ``code.tasks`` (a plugin the Code Agent will write) is accepted; its
   params can only be validated once the module exists, by the consuming stage.

3. what can be checked against the system before anything is built
   (:func:`outline_issues`, from the system plugin's :meth:`~aurora_flow.contracts.SystemPlugin.outline`):
   perturbed and scheduled parameters the system declares, ROM orders within N. Scenario names
   are unique.

Nothing is written and no numerics run here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any

from pydantic import ValidationError

from aurora_flow.contracts import PluginParams, SystemOutline
from aurora_flow.registry import Registry, UnknownPluginError, default_registry
from aurora_flow.spec import (
    EvaluationSpec,
    PipelineSpec,
    PluginRef,
    SpecError,
    SpecIssue,
    did_you_mean,
    dotted,
    issues_from_validation,
)
from aurora_flow.stages.changes import parameter_scales
from aurora_flow.yamlsource import Path, SourceMap, YAMLSyntaxError, load_yaml

#: (path of the plugin reference in the spec, plugin kind)
PLUGIN_SLOTS: tuple[tuple[Path, str], ...] = (
    (("system",), "system"),
    (("data", "excitation"), "excitation"),
    (("rom",), "rom_method"),
    (("control",), "controller"),
    (("llm",), "llm_backend"),
    (("executor",), "executor"),
)

AUTO = "auto"


@dataclass(frozen=True)
class Pipeline:
    """A validated pipeline: the spec, where it came from, and each slot's validated params."""

    spec: PipelineSpec
    source: SourceMap
    params: dict[Path, PluginParams] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)  # what validation found that is not an error

    @property
    def filename(self) -> str:
        return self.source.filename

    def data_dir(self) -> str | None:
        """``data_dir`` of the spec, a relative one resolved against the pipeline file's folder."""
        data_dir = self.spec.data_dir
        if data_dir and not FsPath(data_dir).is_absolute() and self.filename not in ("<python>", "<string>"):
            data_dir = str((FsPath(self.filename).resolve().parent / data_dir).resolve())
        return data_dir

    def ref(self, slot: Path) -> PluginRef:
        obj: Any = self.spec
        for part in slot:
            obj = getattr(obj, part)
        return obj


def shipped_pipelines() -> dict[str, FsPath]:
    """The pipelines installed with the package (``aurora_flow_pipelines``: the repository's
    ``pipelines/`` folder), by name: ``demo``, ``cdplayer``, ``expert/cdplayer``, …"""
    import importlib.util

    spec = importlib.util.find_spec("aurora_flow_pipelines")  # a data-only (namespace) package
    roots = [FsPath(d) for d in (spec.submodule_search_locations or [])] if spec is not None else []
    found: dict[str, FsPath] = {}
    for root in roots:  # the first portion on the path wins, as for modules
        for path in sorted(root.rglob("*.yaml")):
            found.setdefault(str(path.relative_to(root).with_suffix("")), path)
    return found


def load_pipeline(path: str | FsPath, registry: Registry | None = None) -> Pipeline:
    """Read, parse and validate a pipeline file — or a shipped pipeline by name, when no such
    file exists (``aurora run demo``); :class:`SpecError` on any problem."""
    path = FsPath(path)
    if not path.exists() and path.suffix == "":
        shipped = shipped_pipelines()
        if str(path) not in shipped:
            raise SpecError([SpecIssue(str(path), 1, 1, "", "no such pipeline file, and no shipped pipeline of that "
                                       f"name (shipped: {', '.join(shipped)})")])
        path = shipped[str(path)]
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SpecError([SpecIssue(str(path), 1, 1, "", f"cannot read pipeline file: {exc.strerror or exc}")]) from None
    return parse_pipeline(text, str(path), registry)


def load_evaluation_section(path: str | FsPath) -> dict[str, Any]:
    """The evaluation section a design must pass, from a YAML file: a pipeline file's
    ``evaluation:`` or a file that is the section itself (reference, scenarios, duration, …).
    Validated as a pipeline's evaluation section, its errors located in the file
    (:class:`SpecError`); returned as written (defaults are the pipeline's)."""
    path = FsPath(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SpecError([SpecIssue(str(path), 1, 1, "", f"cannot read evaluation file: {exc.strerror or exc}")]) from None
    try:
        data, source = load_yaml(text, str(path))
    except YAMLSyntaxError as exc:
        raise SpecError([SpecIssue(exc.filename, exc.line, exc.column, "", str(exc).split(": ", 1)[1])]) from None
    prefix: Path = ("evaluation",) if isinstance(data, dict) and "evaluation" in data else ()
    section = data["evaluation"] if prefix else data
    if not isinstance(section, dict):
        line, col = source.locate(prefix)
        raise SpecError([SpecIssue(str(path), line, col, dotted(prefix), "the evaluation section must be a mapping "
                                   "(reference, scenarios, duration, …), or a pipeline file that has one")])
    try:
        EvaluationSpec.model_validate(section)
    except ValidationError as exc:
        raise SpecError(issues_from_validation(exc, EvaluationSpec, source, prefix=prefix)) from None
    return section


def parse_pipeline(text: str, filename: str = "<string>", registry: Registry | None = None) -> Pipeline:
    """Validate pipeline YAML ``text`` (see :func:`load_pipeline`)."""
    try:
        data, source = load_yaml(text, filename)
    except YAMLSyntaxError as exc:
        raise SpecError([SpecIssue(exc.filename, exc.line, exc.column, "", str(exc).split(": ", 1)[1])]) from None
    return from_mapping(data, registry, source)


def from_mapping(data: Any, registry: Registry | None = None, source: SourceMap | None = None) -> Pipeline:
    """Validate a pipeline given as plain data (a dict as the YAML would parse to); without a
    ``source`` its errors name the field path only."""
    source = source or SourceMap("<python>")
    if not isinstance(data, dict):
        raise SpecError([SpecIssue(source.filename, 1, 1, "", "a pipeline must be a mapping of sections (system, rom, …)")])
    try:
        spec = PipelineSpec.model_validate(data)
    except ValidationError as exc:
        issues = issues_from_validation(exc, PipelineSpec, source)
        raise SpecError(issues + _raw_plugin_issues(data, source, registry or default_registry(), issues)) from None
    return resolve(spec, source, registry)


def _raw_plugin_issues(data: dict[str, Any], source: SourceMap, registry: Registry,
                       known: list[SpecIssue]) -> list[SpecIssue]:
    """Plugin-level problems of a pipeline whose spec pass failed, so one run reports them all.

    Slots whose raw form is well-formed (a mapping with a string ``plugin``) are checked like
    :func:`resolve` does; slots the spec pass already complained about are left out.
    """
    issues: list[SpecIssue] = []
    reported = {i.path for i in known}
    for slot, kind in PLUGIN_SLOTS:
        raw: Any = data
        for part in slot:
            raw = raw.get(part) if isinstance(raw, dict) else None
        if not isinstance(raw, dict) or not isinstance(raw.get("plugin"), str) or raw["plugin"] == AUTO:
            continue
        if any(path.startswith(dotted(slot)) for path in reported):
            continue
        try:
            plugin = registry.get(kind, raw["plugin"])
        except UnknownPluginError as exc:
            line, col = source.locate(slot + ("plugin",))
            issues.append(SpecIssue(source.filename, line, col, dotted(slot + ("plugin",)), str(exc)))
            continue
        try:
            plugin.Params.model_validate(raw.get("params") or {})
        except ValidationError as exc:
            issues.extend(issues_from_validation(exc, plugin.Params, source, prefix=slot + ("params",)))
    return issues


def from_spec(spec: PipelineSpec, registry: Registry | None = None, name: str = "<python>") -> Pipeline:
    """Validate a pipeline built in Python."""
    return resolve(spec, SourceMap(name), registry)


def resolve(spec: PipelineSpec, source: SourceMap, registry: Registry | None = None) -> Pipeline:
    """Look up every plugin and validate its params (second pass)."""
    registry = registry or default_registry()
    issues: list[SpecIssue] = []
    params: dict[Path, PluginParams] = {}
    probe = Pipeline(spec, source)
    for slot, kind in PLUGIN_SLOTS:
        ref = probe.ref(slot)
        if ref.plugin == AUTO:
            if kind != "excitation":
                line, col = source.locate(slot + ("plugin",))
                issues.append(SpecIssue(source.filename, line, col, dotted(slot + ("plugin",)),
                                        f"'auto' is not supported for {kind}; name a plugin"))
            continue
        if ref.plugin in generated_names(spec, kind):
            continue  # written by the Code Agent: its Params are validated in the stage, after the judge
        try:
            plugin = registry.get(kind, ref.plugin)
        except UnknownPluginError as exc:
            line, col = source.locate(slot + ("plugin",))
            issues.append(SpecIssue(source.filename, line, col, dotted(slot + ("plugin",)), str(exc)))
            continue
        try:
            params[slot] = _anchored(plugin.Params.model_validate(ref.params), source.filename)
        except ValidationError as exc:
            issues.extend(issues_from_validation(exc, plugin.Params, source, prefix=slot + ("params",)))
    issues += _resolve_code_tasks(spec, source, registry, params)
    issues += _scenario_name_issues(spec, source)
    if issues:
        raise SpecError(issues)
    return Pipeline(spec, source, params)


def _scenario_name_issues(spec: PipelineSpec, source: SourceMap) -> list[SpecIssue]:
    """A second scenario of the same name would replace the first's evaluation node."""
    issues, first = [], {}
    for i, scenario in enumerate(spec.evaluation.scenarios):
        if scenario.name in first:
            line, col = source.locate(("evaluation", "scenarios", i, "name"))
            issues.append(SpecIssue(source.filename, line, col, f"evaluation.scenarios[{i}].name",
                                    f"duplicate scenario name {scenario.name!r} (scenarios[{first[scenario.name]}] "
                                    "has it already)"))
        first.setdefault(scenario.name, i)
    return issues


def outline_issues(pipeline: Pipeline, outline: SystemOutline) -> list[SpecIssue]:
    """What the pipeline asks of its system that the system's outline rules out: a perturbed or
    scheduled parameter the system does not declare (with a did-you-mean), a ROM order above N."""
    spec, source = pipeline.spec, pipeline.source
    issues: list[SpecIssue] = []

    def issue(path: Path, message: str) -> None:
        line, col = source.locate(path)
        issues.append(SpecIssue(source.filename, line, col, dotted(path), message))

    if outline.parameters is not None:
        declared = outline.parameters

        def check(name: str, path: Path) -> None:
            if name not in declared:
                issue(path, f"system {spec.system.plugin!r} has no parameter {name!r}{did_you_mean(name, declared)} "
                            f"(declared: {', '.join(declared) or 'none'})")

        for i, scenario in enumerate(spec.evaluation.scenarios):
            for name in parameter_scales(scenario.perturbation):
                check(name, ("evaluation", "scenarios", i, "perturbation", name))
        if spec.system.perturbation is not None:
            check(spec.system.perturbation.parameter, ("system", "perturbation", "parameter"))
        if spec.supervision.gs_parameter is not None:
            check(spec.supervision.gs_parameter, ("supervision", "gs_parameter"))
    duration = spec.evaluation.duration
    for i, scenario in enumerate(spec.evaluation.scenarios):
        at = scenario.perturbation.get("at")
        if duration is not None and at is not None and at >= duration:
            issue(("evaluation", "scenarios", i, "perturbation", "at"),
                  f"the change arrives at {at:g} s, after the run ends (evaluation.duration = {duration:g} s)")
    order = getattr(pipeline.params.get(("rom",)), "order", None)
    if outline.n_states is not None and isinstance(order, int) and order > outline.n_states:
        issue(("rom", "params", "order"), f"order {order} exceeds the system's N = {outline.n_states}")
    return issues


def _anchored(params: PluginParams, filename: str) -> PluginParams:
    """``params`` with each relative file path (fields marked ``PIPELINE_RELATIVE_PATH``) that
    exists next to the pipeline file made absolute; others keep their plugin's own search."""
    folder = FsPath(filename).resolve().parent if FsPath(filename).is_file() else None
    if folder is None:
        return params
    update = {}
    for name, info in type(params).model_fields.items():
        value = getattr(params, name)
        marked = isinstance(info.json_schema_extra, dict) and info.json_schema_extra.get("pipeline_relative_path")
        if marked and isinstance(value, str) and not FsPath(value).expanduser().is_absolute() and (folder / value).exists():
            update[name] = str(folder / value)
    return params.model_copy(update=update) if update else params


def generated_names(spec: PipelineSpec, kind: str) -> set[str]:
    """Names of the ``kind`` plugins the pipeline's ``code.tasks`` generate."""
    return {t.name for t in spec.code.tasks if t.kind == kind}


def _resolve_code_tasks(spec: PipelineSpec, source: SourceMap, registry: Registry,
                        params: dict[Path, PluginParams]) -> list[SpecIssue]:
    """Each code task: a new name for its kind, and an LLM backend that writes code (params validated)."""
    issues: list[SpecIssue] = []

    def issue(path: Path, message: str) -> None:
        line, col = source.locate(path)
        issues.append(SpecIssue(source.filename, line, col, dotted(path), message))

    for i, task in enumerate(spec.code.tasks):
        where: Path = ("code", "tasks", i)
        if task.name in registry.names(task.kind):
            issue(where + ("name",), f"{task.kind} plugin {task.name!r} is already registered "
                                     f"({registry.info(task.kind, task.name).module}); give the generated one a new name")
        ref, ref_path = (task.llm, where + ("llm",)) if task.llm is not None else (spec.llm, ("llm",))
        try:
            backend = registry.get("llm_backend", ref.plugin)
        except UnknownPluginError as exc:
            issue(ref_path + ("plugin",), str(exc))
            continue
        if not getattr(backend, "writes_code", False):
            writers = [n for n in registry.names("llm_backend") if getattr(registry.get("llm_backend", n), "writes_code", False)]
            issue(ref_path + ("plugin",), f"code task {task.name!r}: llm backend {ref.plugin!r} cannot write code "
                                          f"(use one of: {', '.join(writers) or 'none registered'})")
            continue
        if task.llm is not None:
            try:
                params[where + ("llm",)] = backend.Params.model_validate(ref.params)
            except ValidationError as exc:
                issues.extend(issues_from_validation(exc, backend.Params, source, prefix=ref_path + ("params",)))
    return issues


def with_choice(pipeline: Pipeline, slot: Path, plugin_name: str, registry: Registry | None = None) -> Pipeline:
    """The pipeline with an ``auto`` slot filled by the Central Agent's choice (default params)."""
    registry = registry or default_registry()
    kind = dict(PLUGIN_SLOTS)[slot]
    plugin = registry.get(kind, plugin_name)
    ref = pipeline.ref(slot)
    new_params = dict(pipeline.params)
    try:
        new_params[slot] = plugin.Params.model_validate(ref.params)
    except ValidationError as exc:
        raise SpecError(issues_from_validation(exc, plugin.Params, pipeline.source, prefix=slot + ("params",))) from None
    section, attr = slot
    filled = getattr(pipeline.spec, section).model_copy(update={attr: ref.model_copy(update={"plugin": plugin_name})})
    spec = pipeline.spec.model_copy(update={section: filled})
    return Pipeline(spec, pipeline.source, new_params)
