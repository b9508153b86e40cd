"""``matrix_file``: round trips through .npz, .mat and MatrixMarket; metadata; parameter declarations."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.io
import scipy.sparse as sp
from pydantic import ValidationError

from aurora_flow.datasets import DataNotFoundError
from aurora_flow.registry import default_registry
from aurora_flow_plugins.systems._structure import time_scales


def plugin():
    return default_registry().get("system", "matrix_file")


def build(data_dir=None, **params):
    p = plugin()
    return p.build(p.Params.model_validate(params), data_dir=str(data_dir) if data_dir else None)


@pytest.fixture(scope="module")
def chain():
    """A 4-mass chain from msd_chain (sparse A) plus its stiffness operator."""
    p = default_registry().get("system", "msd_chain")
    system = p.build(p.Params(n_masses=4, mass=1.0, stiffness=30.0, damping=0.3, inputs=[0, 3], outputs=[1, 3]))
    return system


def dense(M):
    return M.toarray() if sp.issparse(M) else np.asarray(M)


def test_npz_round_trip_and_computed_time_scales(tmp_path, chain):
    np.savez(tmp_path / "sys.npz", A=dense(chain.A), B=chain.B, C=chain.C)
    system = build(path=str(tmp_path / "sys.npz"), name="chain4")
    np.testing.assert_array_equal(dense(system.A), dense(chain.A))
    assert system.E is None and system.D is None and system.metadata.name == "chain4"
    assert system.metadata.dominant_time_constant == pytest.approx(chain.metadata.dominant_time_constant)
    assert system.metadata.sample_time == chain.metadata.sample_time
    assert system.metadata.input_limits is None


def test_mat_round_trip_keeps_sparse_and_custom_names(tmp_path, chain):
    E = sp.identity(chain.n, format="csc") * 2.0
    scipy.io.savemat(tmp_path / "sys.mat", {"Amat": sp.csc_matrix(chain.A), "Bmat": chain.B, "Cmat": chain.C,
                                            "Emat": E, "Dmat": np.zeros((2, 2))})
    system = build(path=str(tmp_path / "sys.mat"), a="Amat", b="Bmat", c="Cmat", d="Dmat", e="Emat",
                   dominant_time_constant=5.0, fastest_time_constant=0.01, sample_time=0.002,
                   input_limits=[1.0, 3.0], origin="PDE")
    assert sp.issparse(system.A) and sp.issparse(system.E)
    assert system.metadata.descriptor and system.metadata.origin == "PDE"
    assert (system.metadata.dominant_time_constant, system.metadata.sample_time) == (5.0, 0.002)
    assert system.metadata.input_limits == ((-1.0, 1.0), (-3.0, 3.0))
    np.testing.assert_array_equal(system.dense_D(), np.zeros((2, 2)))
    # E = 2 I halves the poles: time scales of the pencil (computed when not declared)
    computed = build(path=str(tmp_path / "sys.mat"), a="Amat", b="Bmat", c="Cmat", e="Emat")
    assert computed.metadata.dominant_time_constant == pytest.approx(2 * chain.metadata.dominant_time_constant)


def test_matrixmarket_directory_and_relative_path_via_data_dir(tmp_path, chain):
    folder = tmp_path / "data" / "chain"
    folder.mkdir(parents=True)
    with open(folder / "chain_c60.A", "wb") as fh:  # named like the rail files (no .mtx suffix)
        scipy.io.mmwrite(fh, sp.coo_matrix(chain.A), symmetry="general")
    scipy.io.mmwrite(folder / "B.mtx", chain.B)
    scipy.io.mmwrite(folder / "chain.C", sp.coo_matrix(chain.C))
    system = build(tmp_path / "data", path="chain", format="mtx")
    assert sp.issparse(system.A)
    np.testing.assert_allclose(dense(system.A), dense(chain.A))
    np.testing.assert_allclose(dense(system.B), chain.B)
    assert system.p == 2


def test_parameter_declaration_scales_the_named_operator(tmp_path, chain):
    n2 = chain.n // 2
    L = sp.lil_matrix(chain.A.shape)
    L[n2:, :n2] = chain.A[n2:, :n2]
    np.savez(tmp_path / "sys.npz", A=dense(chain.A), B=chain.B, C=chain.C, A_K=L.toarray())
    system = build(path=str(tmp_path / "sys.npz"), parameters=[
        {"name": "stiffness", "nominal": 30.0, "unit": "N/m",
         "terms": [{"matrix": "A", "function": "linear", "variable": "A_K"}]}])
    assert system.parameter("stiffness").nominal == 30.0
    stiff = system.at({"stiffness": 1.5})
    reference = chain.at({"stiffness": 1.5})
    np.testing.assert_allclose(dense(stiff.A), dense(reference.A), atol=1e-12)
    lam = np.linalg.eigvals(dense(stiff.A))
    lam0 = np.linalg.eigvals(dense(system.A))
    np.testing.assert_allclose(np.sort(np.abs(lam)), np.sort(np.abs(lam0)) * np.sqrt(1.5), rtol=1e-6)


def test_bad_declarations_and_files_fail_clearly(tmp_path, chain):
    np.savez(tmp_path / "sys.npz", A=dense(chain.A), B=chain.B, C=chain.C)
    with pytest.raises(KeyError, match="no matrix 'A_K'"):
        build(path=str(tmp_path / "sys.npz"),
              parameters=[{"name": "k", "terms": [{"matrix": "A", "function": "linear", "variable": "A_K"}]}])
    with pytest.raises(ValueError, match="inconsistent shapes"):
        np.savez(tmp_path / "bad.npz", A=dense(chain.A), B=chain.B[:3], C=chain.C)
        build(path=str(tmp_path / "bad.npz"))
    with pytest.raises(ValidationError):
        plugin().Params.model_validate({"path": "x.npz", "parameters": [{"name": "k", "terms": [
            {"matrix": "A", "function": "cubic", "variable": "A"}]}]})
    with pytest.raises(DataNotFoundError, match="nope.mat"):
        plugin().preflight(plugin().Params(path="nope.mat"), str(tmp_path))


def test_time_scales_helper_agrees_with_analytic_first_order_system():
    A = np.diag([-1.0, -10.0, -1000.0])
    B = np.ones((3, 1))
    C = np.array([[1.0, 1.0, 1e-9]])  # the −1000 pole is invisible in the output
    tau_dom, tau_fast = time_scales(A, B, C)
    assert tau_dom == pytest.approx(1.0) and tau_fast == pytest.approx(0.1)


def test_the_outline_reads_headers_only_and_agrees_with_build(tmp_path, chain):
    """.mat, .npz and a MatrixMarket directory: N from the headers equals the built model's."""
    from aurora_flow_plugins.systems.matrix_file import header_shapes

    scipy.io.savemat(tmp_path / "sys.mat", {"A": sp.csr_matrix(chain.A), "B": chain.B, "C": chain.C})
    np.savez(tmp_path / "sys.npz", A=dense(chain.A), B=chain.B, C=chain.C)
    folder = tmp_path / "mtx"
    folder.mkdir()
    for name, M in (("A", sp.coo_matrix(chain.A)), ("B", chain.B), ("C", sp.coo_matrix(chain.C))):
        scipy.io.mmwrite(folder / f"chain.{name}", M)
    for path in (tmp_path / "sys.mat", tmp_path / "sys.npz", folder):
        shapes = header_shapes(path, "auto", ("A", "B", "C", "D", "E"))
        assert shapes == {"A": (chain.n, chain.n), "B": chain.B.shape, "C": chain.C.shape}, path
        p = plugin()
        params = p.Params(path=str(path), parameters=[{"name": "k", "terms": [
            {"matrix": "A", "function": "linear", "variable": "A"}]}])
        assert p.outline(params) == type(p.outline(params))(n_states=build(path=str(path)).n, parameters=("k",))


@pytest.mark.parametrize("matrices, message", [
    ({"A": np.eye(4), "B": np.ones((4, 1))}, r"no matrix 'C' \(found of A, B, C, D, E: A, B\)"),
    ({"A": np.eye(4), "B": np.ones((3, 1)), "C": np.ones((1, 4))}, r"inconsistent shapes: B \(3, 1\) \(expected \(4, 1\)\)"),
])
def test_validate_names_a_missing_or_mis_shaped_matrix_with_exit_2(tmp_path, capsys, matrices, message):
    import re

    from aurora_flow import cli

    scipy.io.savemat(tmp_path / "own.mat", matrices)
    pipe = tmp_path / "own.yaml"
    pipe.write_text(f"system:\n  plugin: matrix_file\n  params: {{path: {tmp_path / 'own.mat'}}}\n"
                    "rom: {plugin: balanced_truncation, params: {order: 2}}\ncontrol: {plugin: lqr}\n")
    assert cli.main(["validate", str(pipe)]) == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert f"error: {pipe}:3:11: system.params: " in err and re.search(message, err), err


def test_an_edited_model_file_is_a_new_system_node_not_a_cache_hit(tmp_path, chain):
    from aurora_flow import api

    path = tmp_path / "sys.npz"
    np.savez(path, A=dense(chain.A), B=chain.B, C=chain.C)
    pipe = tmp_path / "p.yaml"
    pipe.write_text(f"system: {{plugin: matrix_file, params: {{path: {path}}}}}\n"
                    "rom: {plugin: balanced_truncation, params: {order: 4}}\ncontrol: {plugin: lqr}\n"
                    "evaluation: {duration: 5.0, plot: false}\n")
    api.run(pipe, cache_dir=tmp_path / "c")
    _, entries = api.plan(pipe, cache_dir=tmp_path / "c")
    assert {e.id: e.status for e in entries}["system"] == "cached"
    np.savez(path, A=dense(chain.A), B=2.0 * chain.B, C=chain.C)  # same path, other matrices
    _, entries = api.plan(pipe, cache_dir=tmp_path / "c")
    assert {e.id: e.status for e in entries}["system"] == "stale"


def test_a_relative_path_is_found_next_to_the_pipeline_file(tmp_path, chain, monkeypatch):
    from aurora_flow import api

    (tmp_path / "models").mkdir()
    np.savez(tmp_path / "models" / "sys.npz", A=dense(chain.A), B=chain.B, C=chain.C)
    pipe = tmp_path / "p.yaml"
    pipe.write_text("system: {plugin: matrix_file, params: {path: models/sys.npz}}\n"
                    "rom: {plugin: balanced_truncation, params: {order: 4}}\ncontrol: {plugin: lqr}\n")
    monkeypatch.chdir(tmp_path.parent)  # not where the model is
    pipeline = api.validate(pipe)
    assert pipeline.params[("system",)].path == str(tmp_path / "models" / "sys.npz")


def test_the_shipped_own_model_example_is_generated_and_runs(tmp_path):
    import importlib.util
    from pathlib import Path

    from aurora_flow import api

    root = Path(__file__).resolve().parents[2] / "pipelines" / "own_model"
    spec = importlib.util.spec_from_file_location("make_model", root / "make_model.py")
    maker = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(maker)
    regenerated = maker.write(tmp_path / "model.npz")
    with np.load(regenerated) as new, np.load(root / "model.npz") as shipped:
        assert sorted(new.files) == sorted(shipped.files) == ["A", "B", "C"]
        for key in new.files:
            np.testing.assert_array_equal(new[key], shipped[key])
    outcome = api.run("own_model", out=tmp_path / "out", cache_dir=tmp_path / "c")
    assert outcome.ok and outcome.result["verdict"]["passed"]
    assert outcome.result["system"]["n_states"] == 10
