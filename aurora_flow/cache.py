"""Persistent result store on diskcache.

Each entry holds the pickled stage output (artifacts with numpy arrays and scipy sparse
matrices round-trip exactly), its SHA-256, and the decoded fingerprint. A read whose bytes
do not match their checksum, or that fails to unpickle, is treated as a miss: the entry is
deleted, a warning is logged, and the node is recomputed and replaced. diskcache's SQLite
store makes concurrent runs on one directory safe; results are stored node by node as they
finish, so a killed run resumes from what it completed.

An index entry per (pipeline, node) remembers the last fingerprint stored, so a plan can say
why a node is stale (params, code or upstream changed). An entry also keeps the output's
content digest (:func:`aurora_flow.fingerprint.content_digest`), which the engine compares for
early cut-off.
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
    nodes: dict[str, int]


class ResultCache:
    """Fingerprint-addressed store of stage outputs."""

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self._store = diskcache.Cache(str(self.directory), timeout=60, size_limit=2**40)

    def close(self) -> None:
        self._store.close()

    def __enter__(self) -> ResultCache:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ----------------------------------------------------------------- results
    def get(self, fp: Fingerprint) -> Any | None:
        """The stored output for ``fp``, or ``None`` (miss, or a corrupt entry now removed)."""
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
            return pickle.loads(payload)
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
        entries = 0
        for key in self._store.iterkeys():
            if isinstance(key, str) and key.startswith(KEY_PREFIX + "/"):
                entries += 1
                node = decode_key(key)["node_id"]
                nodes[node] = nodes.get(node, 0) + 1
        return CacheInfo(str(self.directory), entries, int(self._store.volume()), dict(sorted(nodes.items())))

    def clear(self) -> int:
        return int(self._store.clear(retry=True))
