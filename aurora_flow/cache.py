"""Persistent result store on diskcache.

Each entry holds the pickled stage output (artifacts with numpy arrays and scipy sparse
matrices round-trip exactly), its SHA-256, and the decoded fingerprint. A read whose bytes
do not match their checksum, or that fails to unpickle, is treated as a miss: the entry is
deleted, a warning is logged, and the node is recomputed and replaced. diskcache's SQLite
store makes concurrent runs on one directory safe; results are stored node by node as they
finish, so a killed run resumes from what it completed.

The store has a size limit (``cache.max_size`` in a pipeline, default 4 GiB) and evicts the
least recently used entries beyond it (diskcache's culling on write, up to ten at a time), so a
cache used for months stays bounded and keeps what recent runs read.

An index entry per (pipeline, node) remembers the last fingerprint stored, so a plan can say
why a node is stale (params, code or upstream changed) and ``aurora cache info`` can say what
each pipeline's latest run holds. An entry also keeps the output's content digest
(:func:`aurora_flow.fingerprint.content_digest`), which the engine compares for early cut-off.
"""

from __future__ import annotations

import hashlib
import logging
import os
import pickle
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import diskcache

from aurora_flow.fingerprint import KEY_PREFIX, Fingerprint, decode_key
from aurora_flow.spec import DEFAULT_CACHE_MAX_SIZE

log = logging.getLogger(__name__)

INDEX_PREFIX = "aurora-index/v1"


def default_cache_dir() -> Path:
    """``AURORA_CACHE_DIR`` or the platform's user cache directory."""
    env = os.environ.get("AURORA_CACHE_DIR")
    if env:
        return Path(env)
    import platformdirs

    return Path(platformdirs.user_cache_dir("aurora-flow")) / "results"


@dataclass(frozen=True)
class CacheInfo:
    directory: str
    entries: int
    size_bytes: int
    max_size_bytes: int
    nodes: dict[str, int]
    #: per pipeline: its latest run's nodes, how many of them are still stored and their bytes
    pipelines: dict[str, dict[str, int]]


class ResultCache:
    """Fingerprint-addressed store of stage outputs."""

    def __init__(self, directory: str | Path, max_size: int | None = DEFAULT_CACHE_MAX_SIZE) -> None:
        """Open (or create) the store at ``directory``; ``max_size`` bytes sets its size limit,
        None keeps the limit it was last opened with (inspection commands)."""
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        limit = {} if max_size is None else {"size_limit": int(max_size)}
        self._store = diskcache.Cache(str(self.directory), timeout=60, eviction_policy="least-recently-used", **limit)

    def close(self) -> None:
        self._store.close()

    def __enter__(self) -> ResultCache:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ----------------------------------------------------------------- results
    def get(self, fp: Fingerprint) -> Any | None:
        """The stored output for ``fp``, or ``None`` (miss, or a corrupt entry now removed)."""
        found = self.hit(fp)
        return None if found is None else found[0]

    def hit(self, fp: Fingerprint) -> tuple[Any, float | None] | None:
        """(the stored output, the seconds it took when computed) for ``fp`` in one read of the
        entry, or ``None`` (miss, or a corrupt entry now removed)."""
        try:
            entry = self._store.get(fp.key, default=None, retry=True)
        except Exception as exc:  # noqa: BLE001 - an unreadable store row is a miss
            log.warning("cache entry %s unreadable (%s); recomputing", fp.key, exc)
            self._discard(fp.key)
            return None
        if entry is None:
            return None
        try:
            payload = entry["payload"]
            if hashlib.sha256(payload).hexdigest() != entry["sha256"]:
                raise ValueError("checksum mismatch")
            return pickle.loads(payload), entry.get("seconds")
        except Exception as exc:  # noqa: BLE001 - corruption of any kind is a miss
            log.warning("cache entry %s corrupt (%s); recomputing", fp.key, exc)
            self._discard(fp.key)
            return None

    def put(self, fp: Fingerprint, output: Any, seconds: float, content: str | None = None) -> None:
        """Store ``output`` under ``fp``, with its ``content`` digest when known (early cut-off)."""
        payload = pickle.dumps(output, protocol=pickle.HIGHEST_PROTOCOL)
        entry = {
            "payload": payload,
            "sha256": hashlib.sha256(payload).hexdigest(),
            "content": content,
            "fingerprint": fp.to_dict(),
            "created": time.time(),
            "seconds": seconds,
            "bytes": len(payload),
        }
        self._store.set(fp.key, entry, retry=True)

    def content(self, fp: Fingerprint) -> str | None:
        """The content digest stored with ``fp``'s output (None when absent, unknown or unreadable)."""
        try:
            entry = self._store.get(fp.key, default=None, retry=True)
        except Exception:  # noqa: BLE001 - an unreadable row has no digest
            return None
        return None if entry is None else entry.get("content")

    def contains(self, fp: Fingerprint) -> bool:
        return fp.key in self._store

    def _discard(self, key: str) -> None:
        try:
            self._store.delete(key, retry=True)
        except Exception:  # noqa: BLE001
            log.warning("could not delete corrupt cache entry %s", key)

    # ----------------------------------------------------------------- index
    def remember(self, pipeline: str, fp: Fingerprint) -> None:
        self._store.set(f"{INDEX_PREFIX}/{pipeline}/{fp.node_id}", fp.to_dict(), retry=True)

    def last_fingerprint(self, pipeline: str, node_id: str) -> dict[str, Any] | None:
        try:
            return self._store.get(f"{INDEX_PREFIX}/{pipeline}/{node_id}", default=None, retry=True)
        except Exception:  # noqa: BLE001
            return None

    # ----------------------------------------------------------------- admin
    def info(self) -> CacheInfo:
        nodes: dict[str, int] = {}
        pipelines: dict[str, dict[str, int]] = {}
        entries = 0
        for key in list(self._store.iterkeys()):
            if not isinstance(key, str):
                continue
            if key.startswith(KEY_PREFIX + "/"):
                entries += 1
                node = decode_key(key)["node_id"]
                nodes[node] = nodes.get(node, 0) + 1
            elif key.startswith(INDEX_PREFIX + "/"):
                pipeline = key[len(INDEX_PREFIX) + 1:].rsplit("/", 1)[0]
                row = pipelines.setdefault(pipeline, {"nodes": 0, "stored": 0, "bytes": 0})
                row["nodes"] += 1
                size = self._entry_bytes(self._store.get(key, default=None, retry=True))
                if size is not None:
                    row["stored"] += 1
                    row["bytes"] += size
        return CacheInfo(str(self.directory), entries, int(self._store.volume()), int(self._store.size_limit),
                         dict(sorted(nodes.items())), dict(sorted(pipelines.items())))

    def _entry_bytes(self, fingerprint: dict[str, Any] | None) -> int | None:
        """Bytes of the result an index entry points at; None when it was evicted or replaced."""
        if not isinstance(fingerprint, dict):
            return None
        try:
            entry = self._store.get(Fingerprint(**fingerprint).key, default=None, retry=True)
        except Exception:  # noqa: BLE001 - an unreadable row holds nothing
            return None
        return None if entry is None else int(entry.get("bytes", len(entry["payload"])))

    def clear(self) -> int:
        return int(self._store.clear(retry=True))
