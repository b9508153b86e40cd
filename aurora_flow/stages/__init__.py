"""Stages of the pipeline DAG, one module each: ``run(config, inputs) -> StageOutput``.

A stage looks its plugin up in the registry, validates the plugin's params, calls it, runs
that stage's named checks and returns the artifact and a JSON report. The Central Agent
(:mod:`aurora_flow.stages.central`) assembles the graph of stages from a pipeline.
"""
