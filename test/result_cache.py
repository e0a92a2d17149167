"""Long offline computations of the tests, cached per revision of the code they run.

A validation sweep (hundreds of closed-loop runs and diagnoses) gives the
same result for the same code: the quick loop (``-m "not slow"``) computes
a few of its cases, the full suite all of them, and a second run of either
on an unchanged tree reads them back. The revision is a hash of every
file the results can depend on (``src/``, ``params/``, ``test/*.py``);
any change there starts a new cache. Graph runs are never
cached: their point is the graph working now.

``FURUTA_TEST_CACHE=0`` turns it off; ``FURUTA_TEST_CACHE_DIR`` moves it
(default ``.cache/test-results`` in the checkout, which git ignores).
"""
from __future__ import annotations

import hashlib
import os
import pickle
import shutil
from pathlib import Path
from typing import Callable, Hashable, TypeVar

T = TypeVar("T")
ROOT = Path(__file__).resolve().parents[1]
#: The files whose contents make the revision: the code, its parameters and the
#: tests (a test module's own job code decides what is computed, too).
_SOURCES = ("src/**/*.py", "params/*.yaml", "test/*.py")
_KEEP_REVISIONS = 3


def _revision() -> str:
    digest = hashlib.sha256()
    for pattern in _SOURCES:
        for path in sorted(ROOT.glob(pattern)):
            if "__pycache__" in path.parts or ".egg-info" in str(path):
                continue
            digest.update(str(path.relative_to(ROOT)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:20]


def enabled() -> bool:
    return os.environ.get("FURUTA_TEST_CACHE", "1") != "0"


def cache_dir() -> Path:
    base = Path(os.environ.get("FURUTA_TEST_CACHE_DIR", ROOT / ".cache" / "test-results"))
    return base / REVISION


def _prune(base: Path) -> None:
    """Keep the newest few revisions' caches; older ones cannot be read again."""
    if not base.is_dir():
        return
    old = sorted((p for p in base.iterdir() if p.is_dir() and p.name != REVISION),
                 key=lambda p: p.stat().st_mtime, reverse=True)[_KEEP_REVISIONS - 1:]
    for path in old:
        shutil.rmtree(path, ignore_errors=True)


def cached(key: Hashable, compute: Callable[[], T]) -> T:
    """``compute()``, or its result stored under ``key`` for this revision.

    ``key`` is made of plain values (strings, numbers, tuples of them) whose
    ``repr`` names the computation, e.g. ``("gap_core", "sweep", "coulomb_arm", 1)``.
    A file that does not load (an interrupted write) is computed again.
    """
    if not enabled():
        return compute()
    name = hashlib.sha256(repr(key).encode()).hexdigest()[:24] + ".pkl"
    path = cache_dir() / name
    try:
        with path.open("rb") as f:
            return pickle.load(f)
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError):
        pass
    value = compute()
    path.parent.mkdir(parents=True, exist_ok=True)
    _prune(path.parent.parent)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    with tmp.open("wb") as f:
        pickle.dump(value, f)
    os.replace(tmp, path)       # atomic: a reader sees the whole file or none
    return value


REVISION = _revision()
