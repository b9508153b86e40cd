"""pluggy hook specifications: one hook per plugin kind.

A plugin module (built-in or third-party) is found through the entry-point group
``aurora_flow``; it implements one or more of these hooks, each returning a list of plugin
instances of that kind (subclasses of the bases in :mod:`aurora_flow.contracts`)::

    from aurora_flow.hookspecs import hookimpl

    @hookimpl
    def aurora_rom_methods():
        return [MyReductor()]

pluggy validates every hookimpl against these specs at registration (unknown hook names and
wrong argument names are errors); :mod:`aurora_flow.registry` then checks the returned
objects against the contract.
"""

from __future__ import annotations

from typing import Any

import pluggy

PROJECT = "aurora_flow"
ENTRY_POINT_GROUP = "aurora_flow"

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def aurora_systems() -> list[Any]:
    """Return ``SystemPlugin`` instances (full-order models)."""


@hookspec
def aurora_excitations() -> list[Any]:
    """Return ``ExcitationPlugin`` instances (input signals for the Data stage)."""


@hookspec
def aurora_rom_methods() -> list[Any]:
    """Return ``ROMMethodPlugin`` instances (model-reduction methods)."""


@hookspec
def aurora_controllers() -> list[Any]:
    """Return ``ControllerPlugin`` instances (controller synthesis on a ROM)."""


@hookspec
def aurora_llm_backends() -> list[Any]:
    """Return ``LLMBackendPlugin`` instances (Central/Code Agent reasoning)."""


@hookspec
def aurora_executors() -> list[Any]:
    """Return ``ExecutorPlugin`` instances (serial, process pool, dask, …)."""


@hookspec
def aurora_stages() -> list[Any]:
    """Return ``StagePlugin`` instances (kinds of pipeline node and the module that runs them)."""


HOOK_OF_KIND: dict[str, str] = {
    "system": "aurora_systems",
    "excitation": "aurora_excitations",
    "rom_method": "aurora_rom_methods",
    "controller": "aurora_controllers",
    "llm_backend": "aurora_llm_backends",
    "executor": "aurora_executors",
    "stage": "aurora_stages",
}
