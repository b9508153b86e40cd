"""The result cache: exact round trips, corruption as a miss, fingerprint keys."""

from __future__ import annotations

import logging
import pickle
from pathlib import Path

import diskcache
import numpy as np
import pytest
import scipy.sparse as sp

from aurora_flow import api
from aurora_flow.cache import ResultCache
from aurora_flow.fingerprint import decode_key, fingerprint
from aurora_flow.graph import StageOutput
from aurora_flow.testing import small_pipeline_yaml, tiny_system


def _fp(node_id: str = "rom", config: dict | None = None):
    return fingerprint(node_id, "rom", "pod_galerkin", "0.1.0", ("aurora_flow.stages.rom",), config or {"a": 1}, {})


def test_arrays_and_sparse_matrices_round_trip_exactly(tmp_path: Path):
    rng = np.random.default_rng(0)
    artifact = {
        "dense": rng.standard_normal((7, 5)),
        "complex": rng.standard_normal(4) + 1j * rng.standard_normal(4),
        "ints": np.arange(6, dtype=np.int32).reshape(2, 3),
        "fortran": np.asfortranarray(rng.standard_normal((3, 4))),
        "csr": sp.random(40, 30, density=0.1, format="csr", random_state=1),
        "csc_array": sp.csc_array(sp.random(20, 20, density=0.2, random_state=2)),
        "tiny_system": tiny_system(n=12),
        "nan": np.array([np.nan, np.inf, -0.0]),
    }
    fp = _fp()
    with ResultCache(tmp_path / "c") as cache:
        cache.put(fp, StageOutput(artifact, {"k": 1.5}), 0.1)
    with ResultCache(tmp_path / "c") as cache:  # reopened: read from disk
        got = cache.get(fp)
    assert got.report == {"k": 1.5}
    a = got.artifact
    for key in ("dense", "complex", "ints", "fortran"):
        assert a[key].dtype == artifact[key].dtype and np.array_equal(a[key], artifact[key])
    assert a["fortran"].flags.f_contiguous
    for key in ("csr", "csc_array"):
        assert type(a[key]) is type(artifact[key]) and a[key].format == artifact[key].format
        assert (a[key] != artifact[key]).nnz == 0 and np.array_equal(a[key].indices, artifact[key].indices)
    assert sp.issparse(a["tiny_system"].A) and (a["tiny_system"].A != artifact["tiny_system"].A).nnz == 0
    assert a["tiny_system"].metadata == artifact["tiny_system"].metadata
    np.testing.assert_array_equal(a["nan"], artifact["nan"])
    assert np.signbit(a["nan"][2])


def test_keys_are_readable_and_depend_on_every_part():
    fp = _fp()
    assert decode_key(fp.key) == {"node_id": "rom", "plugin": "pod_galerkin", "version": "0.1.0", "digest": fp.digest}
    assert _fp(config={"a": 2}).digest != fp.digest
    assert fingerprint("rom", "rom", "pod_galerkin", "0.2.0", ("aurora_flow.stages.rom",), {"a": 1}, {}).digest != fp.digest
    assert fingerprint("rom", "rom", "pod_galerkin", "0.1.0", ("aurora_flow.stages.rom",), {"a": 1},
                       {"data": "x"}).digest != fp.digest
    assert fingerprint("rom", "rom", "pod_galerkin", "0.1.0", ("aurora_flow.stages.data",), {"a": 1}, {}).digest != fp.digest
    # dict order does not matter
    assert _fp(config={"a": 1, "b": 2}).digest == _fp(config={"b": 2, "a": 1}).digest


@pytest.mark.parametrize("damage", ["flip_payload", "garbage_row", "bad_pickle"])
def test_corrupted_entry_is_a_miss_recomputed_and_replaced(tmp_path: Path, caplog, damage: str):
    pipe = tmp_path / "p.yaml"
    pipe.write_text(small_pipeline_yaml("corrupt", n=8))
    cache_dir = tmp_path / "cache"
    first = api.run(pipe, cache_dir=cache_dir)
    key = first.nodes["rom"].fingerprint.key
    store = diskcache.Cache(str(cache_dir))
    entry = store[key]
    if damage == "flip_payload":
        payload = bytearray(entry["payload"])
        payload[len(payload) // 2] ^= 0xFF
        store[key] = entry | {"payload": bytes(payload)}
    elif damage == "garbage_row":
        store[key] = b"\x00not an entry"
    else:  # checksum matches, but the bytes do not unpickle
        import hashlib

        bad = b"\x80\x05not a pickle"
        store[key] = entry | {"payload": bad, "sha256": hashlib.sha256(bad).hexdigest()}
    store.close()

    with caplog.at_level(logging.WARNING, logger="aurora_flow.cache"):
        second = api.run(pipe, cache_dir=cache_dir)
    statuses = {k: n.status for k, n in second.nodes.items()}
    assert statuses.pop("rom") == "executed"
    assert set(statuses.values()) == {"cached"}  # fingerprints do not depend on outputs
    assert any("corrupt" in r.getMessage() and key in r.getMessage() for r in caplog.records)
    assert second.result["evaluation"] == first.result["evaluation"]
    with ResultCache(cache_dir) as cache:  # replaced by a valid entry
        restored = cache.get(first.nodes["rom"].fingerprint)
    assert restored is not None and np.array_equal(restored.artifact.Ad, first.nodes["rom"].output.artifact.Ad)


def test_cache_info_and_clear(tmp_path: Path):
    fp = _fp()
    with ResultCache(tmp_path / "c") as cache:
        cache.put(fp, StageOutput(np.ones(3), {}), 0.0)
        cache.remember("pipe", fp)
        assert cache.contains(fp)
        assert cache.last_fingerprint("pipe", "rom")["digest"] == fp.digest
    info = api.cache_info(tmp_path / "c")
    assert info["entries"] == 1 and info["nodes"] == {"rom": 1}
    stored = len(pickle.dumps(StageOutput(np.ones(3), {}), protocol=pickle.HIGHEST_PROTOCOL))
    assert info["pipelines"] == {"pipe": {"nodes": 1, "stored": 1, "bytes": stored}}
    assert api.cache_clear(tmp_path / "c") >= 1
    assert api.cache_info(tmp_path / "c")["entries"] == 0


def test_beyond_its_size_limit_the_store_evicts_the_least_recently_used(tmp_path: Path):
    entry = StageOutput(np.zeros(150 * 1024 // 8), {})  # 150 KiB each, stored as a file
    limit = 3 * 2**20  # about 20 of them
    fps = [_fp(config={"i": i}) for i in range(25)]
    with ResultCache(tmp_path / "c", max_size=limit) as cache:
        for fp in fps[:19]:
            cache.put(fp, entry, 0.0)
        assert cache.get(fps[0]) is not None  # read: now the most recently used
        for fp in fps[19:]:
            cache.put(fp, entry, 0.0)
        assert cache.info().size_bytes <= limit
        assert cache.contains(fps[0]) and cache.contains(fps[-1])
        assert not cache.contains(fps[1])  # the oldest entry nobody read since
    with ResultCache(tmp_path / "c", max_size=None) as cache:  # inspection keeps the limit it was given
        assert cache.info().max_size_bytes == limit


def test_cache_max_size_reads_units_and_rejects_nonsense():
    from aurora_flow.spec import CacheSpec

    assert CacheSpec(max_size="2GiB").max_size == 2 * 1024**3 and CacheSpec(max_size="500MB").max_size == 500 * 10**6
    assert CacheSpec().max_size == 4 * 1024**3
    for bad in ("lots", 0):
        with pytest.raises(ValueError):
            CacheSpec(max_size=bad)


def test_stored_payload_is_a_pickle_with_checksum(tmp_path: Path):
    fp = _fp()
    with ResultCache(tmp_path / "c") as cache:
        cache.put(fp, StageOutput([1, 2], {}), 0.25)
    store = diskcache.Cache(str(tmp_path / "c"))
    entry = store[fp.key]
    store.close()
    assert pickle.loads(entry["payload"]).artifact == [1, 2]
    assert entry["fingerprint"]["digest"] == fp.digest and entry["seconds"] == 0.25


def test_content_digest_ignores_object_identity_and_sees_every_value():
    import pickle

    import numpy as np
    import scipy.sparse as sp

    from aurora_flow.fingerprint import content_digest
    from aurora_flow.testing import tiny_dataset, tiny_rom

    rom = tiny_rom()
    value = {"rom": rom, "data": tiny_dataset(), "sparse": sp.random(20, 20, density=0.1, random_state=0),
             "shared": [rom.Ad, rom.Ad]}
    copy = pickle.loads(pickle.dumps(value))
    assert content_digest(copy) == content_digest(value) is not None
    changed = dict(value, shared=[rom.Ad, rom.Ad + np.finfo(float).eps])
    assert content_digest(changed) != content_digest(value)
    assert content_digest({"x": np.float32(1.0)}) != content_digest({"x": np.float64(1.0)})
