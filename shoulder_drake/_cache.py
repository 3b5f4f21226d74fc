"""The one on-disk cache: folder, content keys, atomic writes, validated loads.

Every prepared artefact (built anatomies, distance fields, rest routes, articular
meshes, stability-table rows, compiled kernels) lives below one folder,
``$SHOULDER_DRAKE_CACHE`` or the user cache folder.  The rules:

* Entries are *content-addressed*: the file name carries a hash of
  everything the entry was built from (:func:`content_key`), so two
  different inputs never share a file and an entry, once valid, is never
  rewritten.
* Writes are atomic: a temporary file in the same folder, then
  ``os.replace``, so a concurrent reader sees the old file or the new one,
  never half of one; two runs writing the same entry write the same bytes.
* Loads are checked: a format tag, a SHA-256 checksum of the payload, and
  the caller's own check (shapes, finite values).  A damaged entry
  (truncated, garbage, wrong shape, NaN) is logged as a warning and
  rebuilt; it is never trusted.
* A filled cache works read-only.  When the folder cannot be written, new
  entries go to a private temporary folder (with a warning) and existing
  ones are still read.  A cache path that is a file is a named error.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import pickle
import tempfile
import zipfile
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ._log import get_logger
from .errors import InputError

log = get_logger(__name__)

#: Environment variable that overrides the cache folder.
ENV = "SHOULDER_DRAKE_CACHE"
#: Format tag of every entry written here; bump to ignore all older entries.
FORMAT = 1

_WRITABLE: dict[Path, bool] = {}
# mkstemp creates files 0600; entries get the usual 0666 & ~umask so a shared cache stays readable.
_UMASK = os.umask(0)
os.umask(_UMASK)
_MODE = 0o666 & ~_UMASK
_FALLBACK: Path | None = None


def cache_root() -> Path:
    """The configured cache folder (``$SHOULDER_DRAKE_CACHE`` or the user cache folder).

    Raises
    ------
    InputError
        If the path exists and is not a folder.
    """
    env = os.environ.get(ENV)
    if env is not None and env.strip() == "":
        raise InputError(f"{ENV} must name a folder, given an empty string.")
    if env:
        root = Path(env).expanduser()
    else:
        import platformdirs

        root = Path(platformdirs.user_cache_dir("shoulder_drake"))
    if root.exists() and not root.is_dir():
        raise InputError(f"the cache folder {str(root)!r} ({ENV if env else 'user cache'}) is a file, not a folder; "
                         f"point {ENV} at a folder.")
    return root


def _is_writable(root: Path) -> bool:
    """Probe once per folder: create it and a temporary file in it."""
    if root not in _WRITABLE:
        try:
            root.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile(dir=root, prefix=".probe"):
                pass
            _WRITABLE[root] = True
        except OSError:
            _WRITABLE[root] = False
    return _WRITABLE[root]


def write_root() -> Path:
    """Where new entries go: the cache folder, or a private temporary folder if it is not writable."""
    global _FALLBACK
    root = cache_root()
    if _is_writable(root):
        return root
    if _FALLBACK is None:
        _FALLBACK = Path(tempfile.mkdtemp(prefix="shoulder_drake_cache_"))
        log.warning("the cache folder %s cannot be written; new cache entries go to %s for this run "
                    "(set %s to a writable folder to keep them)", root, _FALLBACK, ENV)
    return _FALLBACK


def _read_roots() -> list[Path]:
    roots = [cache_root()]
    if _FALLBACK is not None:
        roots.append(_FALLBACK)
    return roots


def content_key(*parts: Any, length: int = 24) -> str:
    """Hex SHA-256 prefix of ``parts``: arrays by dtype, shape and bytes, anything else by ``repr``."""
    h = hashlib.sha256()
    for p in parts:
        if isinstance(p, np.ndarray):
            a = np.ascontiguousarray(p)
            h.update(f"{a.dtype.str}{a.shape}".encode())
            h.update(a)  # the buffer itself: a.tobytes() copied every array first (50 MB per field load)
        else:
            h.update(repr(p).encode())
        h.update(b"\x00")
    return h.hexdigest()[:length]


def _find(relative: str) -> Path | None:
    for root in _read_roots():
        p = root / relative
        if p.is_file():
            return p
    return None


def _write_then_move(path: Path, fill: Callable[[Path], None]) -> Path:
    """``fill(tmp)`` writes a temporary file beside ``path``, which is then moved onto it atomically
    (removed instead if ``fill`` fails)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix or ".tmp")
    os.close(fd)
    try:
        fill(Path(tmp))
        os.chmod(tmp, _MODE)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def _atomic_write(path: Path, data: bytes) -> Path:
    return _write_then_move(path, lambda tmp: tmp.write_bytes(data))


def _damaged(path: Path, why: object) -> None:
    log.warning("cache entry %s is damaged (%s); rebuilding it", path, why)


def _arrays_digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256(f"format{FORMAT}".encode())
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
        h.update(a)
    return h.hexdigest()


def save_arrays(relative: str, arrays: dict[str, np.ndarray]) -> Path:
    """Write arrays as a checksummed ``.npz`` entry (atomic).  ``relative`` holds the content key."""
    arrays = {k: np.asarray(v) for k, v in arrays.items()}
    buf = io.BytesIO()
    np.savez(buf, __sha256__=np.frombuffer(_arrays_digest(arrays).encode(), np.uint8), **arrays)
    return _atomic_write(write_root() / relative, buf.getvalue())


def load_arrays(relative: str, check: Callable[[dict[str, np.ndarray]], None] | None = None
                ) -> dict[str, np.ndarray] | None:
    """The arrays of a valid entry, or None when there is none or it is damaged (warned).

    ``check`` raises ``ValueError`` for content that is well formed but wrong
    (shape, non-finite values).
    """
    path = _find(relative)
    if path is None:
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        stored = arrays.pop("__sha256__", None)
        if stored is None or bytes(stored).decode() != _arrays_digest(arrays):
            raise ValueError("checksum mismatch")
        if check is not None:
            check(arrays)
        return arrays
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, UnicodeDecodeError) as exc:
        _damaged(path, exc)
        return None


def save_json(relative: str, payload: Any) -> Path:
    """Write a JSON payload as a checksummed entry (atomic)."""
    text = json.dumps(payload, sort_keys=True, allow_nan=False)
    doc = {"format": FORMAT, "sha256": hashlib.sha256(text.encode()).hexdigest(), "payload": payload}
    return _atomic_write(write_root() / relative, json.dumps(doc, sort_keys=True, allow_nan=False).encode())


def load_json(relative: str, check: Callable[[Any], None] | None = None) -> Any | None:
    """The payload of a valid JSON entry, or None when there is none or it is damaged (warned)."""
    path = _find(relative)
    if path is None:
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            raise ValueError("unknown format")
        text = json.dumps(doc["payload"], sort_keys=True, allow_nan=False)
        if hashlib.sha256(text.encode()).hexdigest() != doc.get("sha256"):
            raise ValueError("checksum mismatch")
        if check is not None:
            check(doc["payload"])
        return doc["payload"]
    except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError) as exc:
        _damaged(path, exc)
        return None


_PICKLE_TAG = "shoulder_drake-pickle"
#: What a cached pickle may name: anything of these packages (this one's classes, numpy's arrays and
#: dtypes), and these plain builtins.
_PICKLE_PACKAGES = ("shoulder_drake", "numpy")
_PICKLE_BUILTINS = {("builtins", n) for n in ("tuple", "list", "dict", "set", "frozenset", "int", "float", "str",
                                               "bytes", "bool", "complex", "slice", "range", "object")} | {
    ("copyreg", "_reconstructor"), ("types", "MappingProxyType"), ("_codecs", "encode")}


class _OwnUnpickler(pickle.Unpickler):
    """Refuses any global outside :data:`_PICKLE_PACKAGES` and :data:`_PICKLE_BUILTINS`: a planted entry
    cannot run arbitrary code (numpy's own ``.npz`` loads here use ``allow_pickle=False`` for the same reason)."""

    def find_class(self, module: str, name: str):
        if module.partition(".")[0] in _PICKLE_PACKAGES or (module, name) in _PICKLE_BUILTINS:
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"global {module}.{name} is not allowed in a cache entry")


def save_pickle(relative: str, obj: Any) -> Path:
    """Write one of this package's own objects (a built anatomy) as a checksummed pickle entry (atomic).

    The header line holds a tag, :data:`FORMAT` and the payload's SHA-256,
    checked before anything is unpickled; loading then admits only this
    package's classes, numpy's and plain builtins (:class:`_OwnUnpickler`).
    """
    payload = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    head = f"{_PICKLE_TAG} {FORMAT} {hashlib.sha256(payload).hexdigest()}\n".encode()
    return _atomic_write(write_root() / relative, head + payload)


def load_pickle(relative: str, check: Callable[[Any], None] | None = None) -> Any | None:
    """The object of a valid pickle entry, or None when there is none or it is damaged (warned)."""
    path = _find(relative)
    if path is None:
        return None
    try:
        head, sep, payload = path.read_bytes().partition(b"\n")
        parts = head.decode("ascii").split(" ")
        if not sep or len(parts) != 3 or parts[:2] != [_PICKLE_TAG, str(FORMAT)]:
            raise ValueError("unknown format")
        if hashlib.sha256(payload).hexdigest() != parts[2]:
            raise ValueError("checksum mismatch")
        obj = _OwnUnpickler(io.BytesIO(payload)).load()
        if check is not None:
            check(obj)
        return obj
    except Exception as exc:  # whatever a damaged or foreign entry raises: rebuilt, never trusted
        _damaged(path, exc)
        return None


def _file_digest(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def ensure_file(relative: str, write: Callable[[Path], None]) -> Path:
    """A content-addressed file for other programs to read (e.g. a VTK mesh for Drake).

    Returns the existing file when its checksum sidecar (``<name>.sha256``)
    matches; otherwise ``write(tmp)`` fills a temporary file that is then
    moved into place atomically, sidecar last.  A valid file is never
    rewritten, so concurrent runs can read it while another run starts.
    """
    path = _find(relative)
    if path is not None:
        side = path.with_name(path.name + ".sha256")
        try:
            if side.read_text().strip() == _file_digest(path):
                return path
            _damaged(path, "checksum mismatch")
        except FileNotFoundError:
            pass  # another run is between moving the file in and writing its sidecar: write it again, same bytes
        except OSError as exc:
            _damaged(path, exc)
    target = write_root() / relative
    digest: list[str] = []

    def fill(tmp: Path) -> None:
        write(tmp)
        digest.append(_file_digest(tmp))

    _write_then_move(target, fill)
    _atomic_write(target.with_name(target.name + ".sha256"), (digest[0] + "\n").encode())
    return target


def numba_cache_dir() -> Path:
    """Folder for numba's compiled-kernel cache.

    Never raises (it is asked at import time): with an unusable cache folder
    the kernels go to a temporary folder, and the folder's error is raised,
    named, by the first cache entry the run actually needs.
    """
    try:
        return write_root() / "numba"
    except InputError:
        return Path(tempfile.gettempdir()) / f"shoulder_drake_numba_{os.getuid() if hasattr(os, 'getuid') else 0}"


__all__ = ["cache_root", "write_root", "content_key", "save_arrays", "load_arrays", "save_json", "load_json",
           "save_pickle", "load_pickle", "ensure_file", "numba_cache_dir", "ENV"]
