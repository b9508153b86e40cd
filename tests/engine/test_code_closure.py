"""A node's code hash follows the numerics its plugin uses, not just the plugin's own file."""

import importlib
import sys

from aurora_flow import fingerprint as fpm


def test_builtin_plugin_closure_reaches_its_algorithms():
    closure = fpm.code_closure("aurora_flow_plugins.rom_methods.pod_galerkin")
    assert "aurora_flow.algorithms.pod" in closure and "aurora_flow.algorithms.discretization" in closure
    assert "aurora_flow.graph" not in closure  # the engine does not change results


def test_editing_a_helper_module_changes_the_fingerprint(tmp_path, monkeypatch):
    pkg = tmp_path / "fpdemo"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "numerics.py").write_text("def gain():\n    return 1.0\n")
    (pkg / "plugin.py").write_text("from fpdemo.numerics import gain\n\ndef reduce():\n    return gain()\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.import_module("fpdemo.plugin")

    def digest() -> str:
        fpm.code_closure.cache_clear()
        fpm.module_code_hash.cache_clear()
        return fpm.fingerprint("rom", "rom", "demo", "1", ("fpdemo.plugin",), {}, {}).digest

    before = digest()
    assert fpm.code_closure("fpdemo.plugin") == ("fpdemo.numerics", "fpdemo.plugin")
    (pkg / "numerics.py").write_text("def gain():\n    # a comment does not count\n    return 1.0\n")
    importlib.reload(sys.modules["fpdemo.numerics"])
    assert digest() == before
    (pkg / "numerics.py").write_text("def gain():\n    return 2.0\n")
    importlib.reload(sys.modules["fpdemo.numerics"])
    assert digest() != before
    for name in ("fpdemo.plugin", "fpdemo.numerics", "fpdemo"):
        sys.modules.pop(name, None)
    fpm.code_closure.cache_clear()
    fpm.module_code_hash.cache_clear()


def test_supervised_evaluation_fingerprint_covers_the_fault_protocol():
    """A supervised evaluation node runs the scenario, the loop and the fault protocol: editing any
    of them must invalidate its cached results (they used to be missing: the evaluation stage
    imports the scenario lazily, so a changed fault protocol was served stale from the cache)."""
    from aurora_flow.fingerprint import code_closure
    from aurora_flow.registry import default_registry

    closure = set(code_closure(default_registry().stage_module("supervised_evaluation")))
    assert {"aurora_flow.supervision.scenario", "aurora_flow.supervision.faults", "aurora_flow.supervision.runtime",
            "aurora_flow.supervision.monitor", "aurora_flow.supervision.classifier",
            "aurora_flow.stages.control"} <= closure


def test_a_helper_imported_inside_a_function_is_in_the_closure(tmp_path, monkeypatch):
    """Heavy or optional helpers are imported lazily; editing one must still invalidate the cache
    (the panda system's assembly module used to be served stale: panda.build imports it lazily)."""
    pkg = tmp_path / "fplazy"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "helper.py").write_text("def gain():\n    return 1.0\n")
    (pkg / "plugin.py").write_text("def reduce():\n    from .helper import gain\n\n    return gain()\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.import_module("fplazy.plugin")
    try:
        fpm.code_closure.cache_clear()
        fpm.module_code_hash.cache_clear()
        assert fpm.code_closure("fplazy.plugin") == ("fplazy.helper", "fplazy.plugin")
        assert "fplazy.helper" not in sys.modules  # found in the source, hashed from its file
        before = fpm.fingerprint("rom", "rom", "demo", "1", ("fplazy.plugin",), {}, {}).digest
        (pkg / "helper.py").write_text("def gain():\n    return 2.0\n")
        fpm.code_closure.cache_clear()
        fpm.module_code_hash.cache_clear()
        assert fpm.fingerprint("rom", "rom", "demo", "1", ("fplazy.plugin",), {}, {}).digest != before
    finally:
        for name in ("fplazy.plugin", "fplazy.helper", "fplazy"):
            sys.modules.pop(name, None)
        fpm.code_closure.cache_clear()
        fpm.module_code_hash.cache_clear()


def test_the_arm_systems_closure_reaches_their_assembly_and_dynamics():
    closure = set(fpm.code_closure("aurora_flow_plugins.systems.panda"))
    assert {"aurora_flow_plugins.systems._arm_system", "aurora_flow.algorithms.robots.arm",
            "aurora_flow.algorithms.robots.flexible"} <= closure
