"""Benchmark data: where the SLICOT / Oberwolfach matrices are found, fetched and verified.

Each dataset of :data:`REGISTRY` names its file(s) with their public source (a raw-file URL
at a fixed commit of the provenance repository, see ``shared/benchmarks/README.md``), the
SHA-256 of the file bytes (pooch's ``known_hash`` for downloads), and — what a local copy is
checked against — a *matrix fingerprint*: SHA-256 over every loaded matrix's name, shape
and canonical content (CSR float64 with sorted indices and no stored zeros). So a file that
was re-saved (other MAT version, dense instead of sparse) is accepted and a file with the
right name but other matrices fails clearly.

Search order of :func:`locate` (first hit wins):

1. the pipeline's ``data_dir`` (``SystemPlugin.build(..., data_dir=...)``);
2. the directory in ``AURORA_DATA_DIR``;
3. the user cache (``pooch.os_cache("aurora-flow")``, or ``AURORA_DATA_CACHE``), where a
   missing file is downloaded with pooch and checked against the SHA-256.

In a directory a file is looked for at its relative path (``rail_1357/rail_1357_c60.A``) and
by its bare name. Downloads use a (connect, read) timeout of (5 s, 60 s), so an offline
machine fails fast; ``AURORA_OFFLINE=1`` skips the download altogether, and inside
:func:`without_downloads` (``aurora validate``) a missing file raises :class:`DataNotLocal`
instead of being fetched: checking a pipeline never touches the network. When nothing works
a :class:`DataNotFoundError` (a ``FileNotFoundError``, exit code 2 on the CLI) says which
file, where it was looked for, why the download failed and where to get the file.
Sparse matrices stay sparse (``scipy.io.loadmat`` / ``mmread`` already return them so).
"""

from __future__ import annotations

import contextlib
import contextvars
import hashlib
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import scipy.sparse as sp

    from aurora_flow.contracts import Matrix

DOWNLOAD_TIMEOUT = (5.0, 60.0)  # seconds: (connect, read)
CACHE_APP = "aurora-flow"


class DataNotFoundError(FileNotFoundError):
    """A benchmark file is neither in a data directory nor downloadable; the message says all."""


class DataNotLocal(DataNotFoundError):
    """A benchmark file is not in a data directory and downloads are off for this caller
    (:func:`without_downloads`); a run would download it."""


_NO_DOWNLOADS: contextvars.ContextVar[bool] = contextvars.ContextVar("aurora_no_downloads", default=False)


@contextlib.contextmanager
def without_downloads() -> Iterator[None]:
    """Within the block :func:`locate` finds local files only (:class:`DataNotLocal` otherwise)."""
    token = _NO_DOWNLOADS.set(True)
    try:
        yield
    finally:
        _NO_DOWNLOADS.reset(token)


class DataMismatchError(ValueError):
    """A benchmark file was found but its matrices are not the expected ones."""


@dataclass(frozen=True)
class DataFile:
    """One file of a dataset: relative path, public source and SHA-256 of the bytes."""

    path: str
    url: str
    sha256: str
    source: str  # "owner/repo @ commit : path" for the error message

    @property
    def filename(self) -> str:
        return Path(self.path).name


@dataclass(frozen=True)
class BenchmarkData:
    """A benchmark: its files, how they are read, and the fingerprint of the loaded matrices.

    ``fmt`` is ``"mat"`` (one MAT file holding all variables) or ``"mtx"`` (one MatrixMarket
    file per matrix, the file's suffix naming the matrix: ``.A`` → ``A``).
    ``shapes`` maps matrix name to shape; ``fingerprint`` is :func:`matrix_fingerprint` of
    the matrices in ``shapes`` (other variables of the file, e.g. an all-zero ``D``, are
    loaded but not fingerprinted).
    """

    name: str
    fmt: str
    files: tuple[DataFile, ...]
    shapes: Mapping[str, tuple[int, int]]
    fingerprint: str


_PPOLJARE = "https://github.com/ppoljare/rmap_21_22/raw/c966f2053b3d24ad407948f2fb039125b83fded0/"
_QIAN = "https://github.com/elizqian/balancing-bayesian-inference/raw/dcb3d3d6429aea704ace5ff2df502953c38da5c1/"
_MMESS = "https://github.com/mpimd-csc/mmess/raw/7083c9a75a7e3da7b9e80ea3fde44d254dd4a738/DEMOS/models/Data_Rail/"


def _rail(n: int, hashes: Mapping[str, str], shapes: Mapping[str, tuple[int, int]], fingerprint: str) -> BenchmarkData:
    files = tuple(
        DataFile(f"rail_{n}/rail_{n}_c60.{key}", f"{_MMESS}rail_{n}/rail_{n}_c60.{key}", hashes[key],
                 f"mpimd-csc/mmess @ 7083c9a7 : DEMOS/models/Data_Rail/rail_{n}/rail_{n}_c60.{key}")
        for key in ("A", "B", "C", "E")
    )
    return BenchmarkData(f"rail_{n}", "mtx", files, shapes, fingerprint)


#: Fingerprints computed from the files in shared/benchmarks (README table: SHA-256 of the bytes).
REGISTRY: dict[str, BenchmarkData] = {
    "cdplayer": BenchmarkData(
        "cdplayer", "mat",
        (DataFile("cdplayer.mat", _PPOLJARE + "CDplayer.mat",
                  "39ab9733045d05ce95f8de92c40d29db9cb47501facec979f0ae0ace4b4cbdd4",
                  "ppoljare/rmap_21_22 @ c966f205 : CDplayer.mat"),),
        {"A": (120, 120), "B": (120, 2), "C": (2, 120)},
        "cfcf468e7dfb675b753706ab1b34fae993ab093b8a4a81ae63fe99e46ee4fa81",
    ),
    "building": BenchmarkData(
        "building", "mat",
        (DataFile("building.mat", _QIAN + "models/build.mat",
                  "8a74156b8706f9f2c9d1d5ec31ab40ce5f7ea5ddffaff062f4cf6d99331c219f",
                  "elizqian/balancing-bayesian-inference @ dcb3d3d6 : models/build.mat"),),
        {"A": (48, 48), "B": (48, 1), "C": (1, 48)},
        "de8c0747dfe621349173697823da4362cade3dc0f4fe850f68968b6e0b63d256",
    ),
    "iss1r": BenchmarkData(
        "iss1r", "mat",
        (DataFile("iss1r.mat", _PPOLJARE + "iss.mat",
                  "76034af2a36c69e997928a75a4367a4308e5d141603e08a2786952a6fb721a58",
                  "ppoljare/rmap_21_22 @ c966f205 : iss.mat"),),
        {"A": (270, 270), "B": (270, 3), "C": (3, 270)},
        "f1ff1aa5d59740059ecb5248dafadf3a4eb0fa076f37eb2f8b9fe481929cda75",
    ),
    "iss12a": BenchmarkData(
        "iss12a", "mat",
        (DataFile("iss12a.mat", _QIAN + "models/ISS12A.mat",
                  "d8874929a86aad21e2c6c50e63e277515122ee0cec7414aa50f43dc8654ae649",
                  "elizqian/balancing-bayesian-inference @ dcb3d3d6 : models/ISS12A.mat"),),
        {"A": (1412, 1412), "B": (1412, 3), "C": (3, 1412)},
        "26f45f71a9f480d06c5645c77bb8c344f94a344ad2468da400cd19b72f382618",
    ),
    "rail_1357": _rail(
        1357,
        {"A": "699f91a65fc8c87ef3dc30b90933236720e42c6574f172873f31b58101569c10",
         "B": "ccd12ce23ee228941e613ca45af30926603ebdcd01177ad9552e7c7e30ece2fa",
         "C": "9b73b1f7bc7598aa25eea61f623532326b415642c9eafe3aa9030406c008e2bd",
         "E": "6cad446fa26d35a8c802b3818d9ca8ddd769ee61086f0a98d3b9e4bfd7b84fa7"},
        {"A": (1357, 1357), "B": (1357, 7), "C": (6, 1357), "E": (1357, 1357)},
        "3c61077386528e03501f2e94eb7c02c1fadf40bc341cfcab41c893915ed439b5",
    ),
    "rail_5177": _rail(
        5177,
        {"A": "79301a641760828fcb56ff5c3a0b155c986b1f6c68707365fd6f0c05f1928200",
         "B": "598ec968db896706a0b13ee4608f5ff198711179af12022ab8773366e7153d46",
         "C": "92cc4ec07f40efc79d2cebab279a3ee480d7894b370938d7517f90019b8179d2",
         "E": "aa3a3bdc56439486a28256fe02beffb435046fd9c53cb907bf535d1a77fbd5fa"},
        {"A": (5177, 5177), "B": (5177, 7), "C": (6, 5177), "E": (5177, 5177)},
        "56c4bc15be964794ade59ae2a82fb0f7a6167ec46459805c99b82fc3afa1fa90",
    ),
}


# --------------------------------------------------------------------------- fingerprints


def canonical_csr(M: Any) -> sp.csr_array:
    """``M`` (dense or sparse, any numeric dtype) as CSR float64, sorted indices, no stored zeros."""
    import scipy.sparse as sp

    S = sp.csr_array(M, dtype=np.float64) if sp.issparse(M) else sp.csr_array(np.asarray(M, dtype=np.float64))
    S = S.copy()
    S.eliminate_zeros()
    S.sum_duplicates()
    S.sort_indices()
    return S


def matrix_fingerprint(matrices: Mapping[str, Any]) -> str:
    """SHA-256 over name, shape and canonical CSR content (indptr, indices int64; data float64 LE)."""
    h = hashlib.sha256()
    for name in sorted(matrices):
        S = canonical_csr(matrices[name])
        h.update(f"{name}:{S.shape[0]}x{S.shape[1]};".encode())
        h.update(np.ascontiguousarray(S.indptr, dtype="<i8").tobytes())
        h.update(np.ascontiguousarray(S.indices, dtype="<i8").tobytes())
        h.update(np.ascontiguousarray(S.data, dtype="<f8").tobytes())
    return h.hexdigest()


# --------------------------------------------------------------------------- locating


def cache_dir() -> Path:
    """Where downloads go: ``AURORA_DATA_CACHE`` or pooch's per-user cache for aurora-flow."""
    env = os.environ.get("AURORA_DATA_CACHE")
    if env:
        return Path(env)
    import pooch

    return Path(pooch.os_cache(CACHE_APP)) / "benchmarks"


def search_dirs(data_dir: str | os.PathLike[str] | None = None) -> list[tuple[str, Path]]:
    """The directories searched, in order, each with where it came from."""
    dirs: list[tuple[str, Path]] = []
    if data_dir:
        dirs.append(("pipeline data_dir", Path(data_dir)))
    if os.environ.get("AURORA_DATA_DIR"):
        dirs.append(("AURORA_DATA_DIR", Path(os.environ["AURORA_DATA_DIR"])))
    dirs.append(("download cache", cache_dir()))
    return dirs


def _find(file: DataFile, directory: Path) -> Path | None:
    for candidate in (directory / file.path, directory / file.filename):
        if candidate.is_file():
            return candidate
    return None


def _http_download(url: str, output_file: str, pooch_obj: Any) -> None:
    import pooch

    pooch.HTTPDownloader(timeout=DOWNLOAD_TIMEOUT)(url, output_file, pooch_obj)


#: The downloader pooch calls (``(url, output_file, pooch) -> None``); tests replace it.
downloader: Callable[[str, str, Any], None] = _http_download


def _download(file: DataFile, target_dir: Path) -> Path:
    import pooch

    path = pooch.retrieve(file.url, known_hash=f"sha256:{file.sha256}", fname=file.filename,
                          path=target_dir / Path(file.path).parent, downloader=downloader, progressbar=False)
    return Path(path)


def locate(name: str, data_dir: str | os.PathLike[str] | None = None) -> list[Path]:
    """Paths of dataset ``name``'s files (see the module docstring for the search order).

    Raises :class:`DataNotFoundError` naming the file, the places searched and the source.
    """
    dataset = REGISTRY[name]
    found: list[Path] = []
    dirs = search_dirs(data_dir)
    for file in dataset.files:
        hit = next((p for _, d in dirs if (p := _find(file, d)) is not None), None)
        if hit is None:
            hit = _fetch_or_fail(dataset, file, dirs)
        found.append(hit)
    return found


def _fetch_or_fail(dataset: BenchmarkData, file: DataFile, dirs: Sequence[tuple[str, Path]]) -> Path:
    error: type[DataNotFoundError] = DataNotFoundError
    if os.environ.get("AURORA_OFFLINE", "").strip() not in ("", "0"):
        reason = "download skipped (AURORA_OFFLINE is set)"
    elif _NO_DOWNLOADS.get():
        reason, error = "not downloaded here (`aurora run` downloads it into the download cache)", DataNotLocal
    else:
        try:
            return _download(file, dirs[-1][1])
        except Exception as exc:  # noqa: BLE001 - any download failure becomes the clear message below
            reason = f"download failed ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})"
    places = "; ".join(f"{origin}: {d}" for origin, d in dirs)
    raise error(
        f"benchmark file '{file.path}' of dataset '{dataset.name}' not found (looked in {places}) "
        f"and {reason}.\n"
        f"  Get it from {file.url}\n"
        f"  (source {file.source}, sha256 {file.sha256}),\n"
        f"  save it as <dir>/{file.path} and set AURORA_DATA_DIR=<dir> or the pipeline's data_dir: <dir>."
    )


# --------------------------------------------------------------------------- loading


def read_matrix_file(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Variables of a ``.mat`` (scipy.io.loadmat), ``.npz`` (numpy or scipy.sparse) or MatrixMarket file.

    A MatrixMarket file holds one matrix; it is returned under the key ``"matrix"``. Sparse
    matrices come back as scipy sparse (CSR/CSC), dense ones as ndarrays.
    """
    import scipy.io
    import scipy.sparse as sp

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".mat":
        raw = scipy.io.loadmat(str(path))
        return {k: v for k, v in raw.items() if not k.startswith("__")}
    if suffix == ".npz":
        try:
            return {"matrix": sp.load_npz(str(path))}
        except (ValueError, KeyError):
            pass
        with np.load(str(path), allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    M = scipy.io.mmread(str(path))
    return {"matrix": M.tocsr() if sp.issparse(M) else np.asarray(M)}


def _tidy(M: Any) -> Matrix:
    import scipy.sparse as sp

    if sp.issparse(M):
        return sp.csr_matrix(M, dtype=np.float64)
    return np.asarray(M, dtype=np.float64)


def load_matrices(name: str, data_dir: str | os.PathLike[str] | None = None, *, verify: bool = True) -> dict[str, Matrix]:
    """Locate and load dataset ``name``: ``{"A": ..., "B": ..., "C": ..., ["D", "E"]}`` as float64.

    Sparse matrices stay sparse (CSR). With ``verify``, shapes and the matrix fingerprint
    are checked against the registry (:class:`DataMismatchError` otherwise).
    """
    dataset = REGISTRY[name]
    paths = locate(name, data_dir)
    mats: dict[str, Any] = {}
    if dataset.fmt == "mat":
        mats = {k: v for k, v in read_matrix_file(paths[0]).items() if k in ("A", "B", "C", "D", "E")}
    else:
        for file, path in zip(dataset.files, paths):
            mats[Path(file.path).suffix.lstrip(".")] = read_matrix_file(path)["matrix"]
    mats = {k: _tidy(v) for k, v in mats.items()}
    if verify:
        _verify(dataset, mats, paths)
    return mats


def _verify(dataset: BenchmarkData, mats: Mapping[str, Any], paths: Sequence[Path]) -> None:
    where = ", ".join(str(p) for p in paths)
    for key, shape in dataset.shapes.items():
        if key not in mats:
            raise DataMismatchError(f"dataset '{dataset.name}' ({where}): matrix {key} is missing")
        if tuple(mats[key].shape) != tuple(shape):
            raise DataMismatchError(
                f"dataset '{dataset.name}' ({where}): {key} has shape {mats[key].shape}, expected {shape}")
    digest = matrix_fingerprint({k: mats[k] for k in dataset.shapes})
    if digest != dataset.fingerprint:
        raise DataMismatchError(
            f"dataset '{dataset.name}' ({where}): the matrices differ from the published benchmark "
            f"(fingerprint {digest[:16]}…, expected {dataset.fingerprint[:16]}…); replace the file by the "
            f"one from {dataset.files[0].url}")

