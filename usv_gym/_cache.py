"""Invalidate numba's on-disk kernel cache when any kernel source of the project changes.

numba (``cache=True``) keys a cached kernel on the source file of the function it compiled, but the
kernels here inline helpers from other files: ``sim_step`` (``core.py``) inlines the dynamics
(``dynamics.py``), the disturbances and the paths; the controllers' kernels inline the guidance. An
edit to ``dynamics.py`` alone would leave a stale ``sim_step`` in the cache, silently running the old
equations. So, before any kernel is loaded, :func:`check` hashes every ``.py`` file of the packages
that hold kernels and, when the digest differs from the one stored beside the cache, deletes that
package's cached kernels (they are recompiled on first use, ~1 min once).
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
from pathlib import Path

from .io import atomic_write_text

STAMP = "usv_gym_kernel_sources.sha256"
KERNEL_PACKAGES = ("usv_gym", "controllers", "agents")  # with their subpackages


def package_dirs() -> list[Path]:
    """Source directories of the kernel packages that are installed (subpackages included)."""
    dirs: list[Path] = []
    for name in KERNEL_PACKAGES:
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            continue
        if spec is None or not spec.submodule_search_locations:
            continue
        for loc in spec.submodule_search_locations:
            root = Path(loc)
            dirs += [root] + sorted(p.parent for p in root.rglob("*/__init__.py") if "__pycache__" not in p.parts)
    return dirs


def sources_digest(dirs: list[Path]) -> str:
    """sha256 over the names and contents of every ``.py`` file directly in ``dirs``."""
    h = hashlib.sha256()
    for d in sorted(set(dirs)):
        for f in sorted(d.glob("*.py")):
            h.update(str(f.relative_to(d.parent)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def cache_dirs(src: Path) -> list[Path]:
    """Where numba may keep the cache of kernels defined in ``src``: the in-tree ``__pycache__`` (first),
    then the ``NUMBA_CACHE_DIR`` and user-wide locations it uses when the tree is not writable."""
    out = [src / "__pycache__"]
    with contextlib.suppress(Exception):  # numba's locators are internal API: losing them costs only this guard
        from numba.core import caching, config

        sub = caching._CacheLocator.get_suitable_cache_subpath(str(src / "__init__.py"))
        if config.CACHE_DIR:
            out.append(Path(config.CACHE_DIR) / sub)
        out.append(Path(caching.AppDirs(appname="numba", appauthor=False).user_cache_dir) / sub)
    return out


def check(dirs: list[Path] | None = None) -> list[Path]:
    """Delete cached kernels whose sources may have changed; returns the cache files removed.

    One digest covers all kernel packages (a kernel may inline code from any of them). Unwritable
    locations are skipped: numba then does not write there either.
    """
    dirs = package_dirs() if dirs is None else dirs
    if not dirs:
        return []
    digest = sources_digest(dirs)
    removed: list[Path] = []
    for src in dirs:
        for j, cache in enumerate(cache_dirs(src)):
            stamp = cache / STAMP
            try:
                if stamp.read_text().strip() == digest:
                    continue
            except OSError:
                pass
            try:
                if j == 0:  # numba's first choice: stamp it even before the first kernel is cached
                    cache.mkdir(exist_ok=True)
                elif not cache.is_dir():
                    continue
                for f in [*cache.glob("*.nbi"), *cache.glob("*.nbc")]:
                    with contextlib.suppress(FileNotFoundError):
                        f.unlink()
                        removed.append(f)
                atomic_write_text(stamp, digest + "\n")
            except OSError:
                continue
    return removed
