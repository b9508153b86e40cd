"""Registry: contract violations at registration are RegistryErrors naming the distribution."""

from __future__ import annotations

from importlib import metadata
from typing import ClassVar

import numpy as np
import pytest
from pydantic import BaseModel

from aurora_flow import registry as registry_module
from aurora_flow.contracts import ExcitationPlugin, ExcitationSignal, NoParams, PluginParams, ROMMethodPlugin
from aurora_flow.hookspecs import hookimpl
from aurora_flow.registry import Registry, RegistryError, UnknownPluginError


class Sine(ExcitationPlugin):
    name: ClassVar[str] = "sine_test"
    version: ClassVar[str] = "1.0"
    Params: ClassVar[type[PluginParams]] = NoParams

    def generate(self, params, n_inputs, n_steps, sample_time, seed, amplitude):
        return ExcitationSignal(np.zeros((n_steps, n_inputs)), sample_time)


def _module(hook: str, returned):
    """An object implementing one hook that returns ``returned``."""
    impl = hookimpl(lambda: returned)
    impl.__name__ = hook
    return type("FakeModule", (), {hook: staticmethod(impl)})()


def _register(reg: Registry, hook: str, returned, dist: str = "bad-dist"):
    return reg.register_module(_module(hook, returned), distribution=dist, entry_point="ep")


def test_valid_plugin_registers_with_its_distribution():
    reg = Registry()
    (info,) = _register(reg, "aurora_excitations", [Sine()], dist="good-dist")
    assert (info.kind, info.name, info.distribution, info.module) == ("excitation", "sine_test", "good-dist", __name__)
    assert reg.get("excitation", "sine_test") is info.plugin
    assert reg.names("excitation") == ["sine_test"]


def test_duplicate_names_name_both_distributions():
    reg = Registry()
    _register(reg, "aurora_excitations", [Sine()], dist="first-dist")
    with pytest.raises(RegistryError, match=r"'second-dist'.*duplicate excitation name 'sine_test'.*'first-dist'"):
        _register(reg, "aurora_excitations", [Sine()], dist="second-dist")
    assert reg.info("excitation", "sine_test").distribution == "first-dist"


def test_duplicate_of_a_builtin_is_refused():
    reg = Registry.from_entry_points()

    class FakePRBS(Sine):
        name: ClassVar[str] = "prbs"

    with pytest.raises(RegistryError, match=r"distribution 'bad-dist'.*already registered by distribution 'aurora-flow'"):
        _register(reg, "aurora_excitations", [FakePRBS()])


def test_duplicate_within_one_module_rolls_back_everything():
    reg = Registry()
    with pytest.raises(RegistryError, match="duplicate"):
        _register(reg, "aurora_excitations", [Sine(), Sine()])
    assert reg.names("excitation") == []


def test_missing_attribute():
    class NoVersion(ExcitationPlugin):
        name: ClassVar[str] = "no_version"
        Params: ClassVar[type[PluginParams]] = NoParams

        def generate(self, *args):
            raise NotImplementedError

    with pytest.raises(RegistryError, match=r"distribution 'bad-dist'.*'no_version'.*missing required attribute 'version'"):
        _register(Registry(), "aurora_excitations", [NoVersion()])


def test_params_must_forbid_extra_keys():
    class Lax(BaseModel):
        gain: float = 1.0

    class LaxPlugin(Sine):
        name: ClassVar[str] = "lax"
        Params: ClassVar[type[BaseModel]] = Lax

    with pytest.raises(RegistryError, match=r"distribution 'bad-dist'.*Params must forbid unknown keys"):
        _register(Registry(), "aurora_excitations", [LaxPlugin()])


def test_params_must_be_a_pydantic_model():
    class NotAModel(Sine):
        name: ClassVar[str] = "not_a_model"
        Params: ClassVar[type] = dict

    with pytest.raises(RegistryError, match="Params must be a pydantic BaseModel"):
        _register(Registry(), "aurora_excitations", [NotAModel()])


def test_hook_returning_a_class_instead_of_an_instance():
    with pytest.raises(RegistryError, match=r"distribution 'bad-dist'.*returned the class Sine; return an instance"):
        _register(Registry(), "aurora_excitations", [Sine])


def test_wrong_base_and_bad_names():
    with pytest.raises(RegistryError, match=r"must be an instance of aurora_flow.contracts.ROMMethodPlugin"):
        _register(Registry(), "aurora_rom_methods", [Sine()])

    class Shouting(Sine):
        name: ClassVar[str] = "Shouting-Name"

    with pytest.raises(RegistryError, match="lower-case identifier"):
        _register(Registry(), "aurora_excitations", [Shouting()])


def test_hook_must_return_a_list():
    with pytest.raises(RegistryError, match=r"'bad-dist'.*must return a list of plugins, got Sine"):
        _register(Registry(), "aurora_excitations", Sine())


def test_unknown_hook_name_is_an_invalid_implementation():
    reg = Registry()
    with pytest.raises(RegistryError, match=r"distribution 'bad-dist'.*invalid hook implementation"):
        _register(reg, "aurora_rom_method", [])  # typo: the hook is aurora_rom_methods
    _register(reg, "aurora_excitations", [Sine()])  # the registry is still usable


def test_broken_entry_point_names_its_distribution(monkeypatch):
    broken = metadata.EntryPoint("broken", "aurora_flow_no_such_module_xyz", "aurora_flow")
    monkeypatch.setattr(registry_module.metadata, "entry_points", lambda group: [broken])
    with pytest.raises(RegistryError, match=r"entry point 'broken'.*failed to import: ModuleNotFoundError"):
        Registry.from_entry_points()


def test_unknown_plugin_suggests_the_closest_name():
    reg = Registry.from_entry_points()
    with pytest.raises(UnknownPluginError) as info:
        reg.get("rom_method", "pod_galerkn")
    assert "did you mean 'pod_galerkin'?" in str(info.value)
    assert "pod_galerkin" in str(info.value).split("registered: ", 1)[1]
    with pytest.raises(ValueError, match="unknown plugin kind"):
        reg.get("reductor", "pod_galerkin")


def test_rom_plugin_base_is_checked_by_kind():
    class Reductor(ROMMethodPlugin):
        name: ClassVar[str] = "reductor_test"
        version: ClassVar[str] = "1"
        Params: ClassVar[type[PluginParams]] = NoParams

        def reduce(self, system, data, params, sample_time):
            raise NotImplementedError

    (info,) = _register(Registry(), "aurora_rom_methods", [Reductor()])
    assert info.kind == "rom_method"


def test_a_third_party_stage_runs_in_the_engine_by_its_declaration(tmp_path, monkeypatch):
    """A stage declared by a plugin module runs its nodes through the engine unchanged: the node
    carries the declared module; the engine imports it and calls run(config, inputs)."""
    import types

    import networkx as nx

    from aurora_flow.cache import ResultCache
    from aurora_flow.contracts import StagePlugin
    from aurora_flow.executors import SerialExecutor
    from aurora_flow.graph import Node, StageOutput, add_node, run_graph

    (tmp_path / "my_stage_module.py").write_text(
        "from aurora_flow.graph import StageOutput\n"
        "def run(config, inputs):\n"
        "    return StageOutput(inputs['x'] * config['factor'], {'scaled': True})\n")
    monkeypatch.syspath_prepend(str(tmp_path))

    class Scale(StagePlugin):
        name = "scale"
        version = "0.1"
        Params = NoParams
        module = "my_stage_module"

    plugin_module = types.SimpleNamespace(aurora_stages=hookimpl(lambda: [Scale()]))
    registry = Registry()
    registry.register_module(plugin_module, distribution="my-dist")
    assert registry.stage_module("scale") == "my_stage_module"

    (tmp_path / "source.py").write_text(
        "from aurora_flow.graph import StageOutput\n"
        "def run(config, inputs):\n"
        "    return StageOutput(3.0, {})\n")
    graph = nx.DiGraph()
    add_node(graph, Node("source", "source", "source", "", "", "", {}))
    add_node(graph, Node("scaled", "scale", registry.stage_module("scale"), "", "", "", {"factor": 2.0}), {"x": "source"})
    results = run_graph(graph, cache=ResultCache(tmp_path / "cache"), pipeline_name="p", executor=SerialExecutor(),
                        executor_params=NoParams())
    assert results["scaled"].status == "executed", results["scaled"].error
    assert results["scaled"].output.artifact == 6.0 and results["scaled"].output.report == {"scaled": True}
    assert isinstance(results["scaled"].output, StageOutput)
