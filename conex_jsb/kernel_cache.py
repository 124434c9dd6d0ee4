"""numba's disk cache kept fresh across the package's source files.

numba keys a cached kernel on its own file only: a kernel compiled with code from another file (the stepping
loop in ``sim/integrate.py`` runs ``load/model.py``'s derivative inlined) keeps the old code when only that
other file changes. :func:`ensure_fresh` closes the gap at the first kernel use (never at import): for each
imported module of the package that defines kernels it hashes the sources of the module and of every module
whose kernels it calls (transitively) and compares the digest with the module's stamp; a module whose stamp
differs has its kernels' cache entries dropped (numba's public ``Dispatcher.recompile``, which flushes the
cache and recompiles what is already compiled) before anything runs, and its stamp rewritten. Cost: a few
milliseconds once per process, then a length check of ``sys.modules`` per call.

Stamps live beside numba's cache: ``$NUMBA_CACHE_DIR/conex_jsb`` when that is set, else the package's
``__pycache__``. Where neither is writable (a read-only install, whose sources nobody edits) nothing is done.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

import numba
from numba.extending import is_jitted

PACKAGE_DIR = Path(__file__).resolve().parent
PACKAGE = PACKAGE_DIR.name
STAMP_SUFFIX = ".kernel-sources"

_state = {"n_modules": -1, "fresh": set(), "files": {}, "kernels": {}}


def _jitted(name: str) -> list:
    """The kernels module ``name`` holds by name (its own and imported ones), looked up once per process."""
    memo = _state["kernels"]
    if name not in memo:
        memo[name] = [v for v in list(vars(sys.modules[name]).values())
                      if getattr(v, "py_func", None) is not None and is_jitted(v)]
    return memo[name]


def _kernels(module) -> list:
    return [v for v in _jitted(module.__name__) if v.py_func.__module__ == module.__name__]


def kernel_closure(module) -> list[str]:
    """Names of the modules whose code ``module``'s kernels can compile in: the module and, transitively, the
    modules defining the kernels it refers to by name."""
    seen, todo = set(), [module.__name__]
    while todo:
        name = todo.pop()
        if name in seen or name not in sys.modules:
            continue
        seen.add(name)
        todo.extend(v.py_func.__module__ for v in _jitted(name))
    return sorted(seen)


def _source(name: str) -> bytes:
    files = _state["files"]
    if name not in files:
        path = getattr(sys.modules[name], "__file__", None)
        try:
            files[name] = Path(path).read_bytes() if path else b""
        except OSError:
            files[name] = b""
    return files[name]


def kernel_sources_digest(module) -> str:
    """sha256 over the names and source text of :func:`kernel_closure` of ``module``."""
    h = hashlib.sha256()
    for name in kernel_closure(module):
        h.update(name.encode() + b"\0" + _source(name) + b"\0")
    return h.hexdigest()


def stamp_dir() -> Path:
    cache_dir = numba.config.CACHE_DIR
    return Path(cache_dir) / PACKAGE if cache_dir else PACKAGE_DIR / "__pycache__"


def ensure_fresh() -> list[str]:
    """Drop stale cache entries of the package's imported kernel modules (see the module docstring). Returns
    the names of the modules whose kernels were refreshed (empty on the fast path)."""
    if len(sys.modules) == _state["n_modules"]:
        return []
    _state["n_modules"] = len(sys.modules)
    directory = stamp_dir()
    refreshed = []
    for name, module in list(sys.modules.items()):
        if module is None or name in _state["fresh"] or not (name == PACKAGE or name.startswith(PACKAGE + ".")):
            continue
        _state["fresh"].add(name)
        kernels = _kernels(module)
        if not kernels:
            continue
        digest = kernel_sources_digest(module)
        stamp = directory / f"{name}{STAMP_SUFFIX}"
        try:
            if stamp.read_text() == digest:
                continue
        except OSError:
            pass
        # kernels not yet used: their cache index is flushed; used ones recompiled from the current sources
        for d in sorted(kernels, key=lambda d: bool(d.signatures)):
            d.recompile()
        try:
            directory.mkdir(parents=True, exist_ok=True)
            tmp = stamp.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(digest)
            tmp.replace(stamp)
        except OSError:
            pass
        refreshed.append(name)
    return refreshed
