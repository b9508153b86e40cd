"""Stages of the pipeline DAG, one module each: ``run(config, inputs) -> StageOutput``.

A stage looks its plugin up in the registry, validates the plugin's params, calls it, runs
that stage's named checks and returns the artifact and a JSON report. The Central Agent
(:mod:`aurora_flow.stages.central`) assembles the graph of stages from a pipeline.

The built-in stages are declared here as :class:`~aurora_flow.contracts.StagePlugin` instances
and registered through the ``aurora_flow`` entry point, as a third-party stage would be; the
engine runs a node by its stage's declared module and knows no stage by name.
"""

from __future__ import annotations

from typing import ClassVar

from aurora_flow.contracts import PluginParams, StagePlugin
from aurora_flow.hookspecs import hookimpl


class _NoParams(PluginParams):
    """A stage's configuration travels in its nodes' configs, not in plugin params."""


class _BuiltinStage(StagePlugin):
    version: ClassVar[str] = "1.0.0"
    Params: ClassVar[type[PluginParams]] = _NoParams


class SystemStage(_BuiltinStage):
    name: ClassVar[str] = "system"
    module: ClassVar[str] = "aurora_flow.stages.system"
    description: ClassVar[str] = "build the full-order model"


class DataStage(_BuiltinStage):
    name: ClassVar[str] = "data"
    module: ClassVar[str] = "aurora_flow.stages.data"
    description: ClassVar[str] = "excite the full-order model, check data quality"


class ROMStage(_BuiltinStage):
    name: ClassVar[str] = "rom"
    module: ClassVar[str] = "aurora_flow.stages.rom"
    description: ClassVar[str] = "reduce and validate"


class ControlStage(_BuiltinStage):
    name: ClassVar[str] = "control"
    module: ClassVar[str] = "aurora_flow.stages.control"
    description: ClassVar[str] = "design on the ROM and verify"


class EvaluationStage(_BuiltinStage):
    name: ClassVar[str] = "evaluation"
    module: ClassVar[str] = "aurora_flow.stages.evaluation"
    description: ClassVar[str] = "one closed-loop scenario on the full-order model"


class SupervisedEvaluationStage(_BuiltinStage):
    name: ClassVar[str] = "supervised_evaluation"
    module: ClassVar[str] = "aurora_flow.supervision.scenario"
    description: ClassVar[str] = "one closed-loop scenario under online supervision, or one fault trial"


class AdaptationStage(_BuiltinStage):
    name: ClassVar[str] = "adaptation"
    module: ClassVar[str] = "aurora_flow.stages.adaptation"
    description: ClassVar[str] = "a supervision response's ROM update"


class CodeStage(_BuiltinStage):
    name: ClassVar[str] = "code"
    module: ClassVar[str] = "aurora_flow.stages.code"
    description: ClassVar[str] = "generate, judge and store plugin code"


@hookimpl
def aurora_stages() -> list[StagePlugin]:
    return [SystemStage(), DataStage(), ROMStage(), ControlStage(), EvaluationStage(), SupervisedEvaluationStage(),
            AdaptationStage(), CodeStage()]
