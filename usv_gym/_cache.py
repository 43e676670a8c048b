"""Invalidate numba's on-disk kernel cache when, and only when, the code a kernel is built from changes.

numba (``cache=True``) keys a cached kernel on the source file of the function it compiled, but the
kernels here inline helpers from other files: ``sim_step`` (``core.py``) inlines the dynamics
(``dynamics.py``), the disturbances and the paths; the controllers' kernels inline the guidance; the
gain tuner's fused decision kernel binds the controllers' row laws. An edit to ``dynamics.py`` alone
would leave a stale ``sim_step`` in the cache, silently running the old equations. So, before any
kernel is loaded, :func:`check` hashes the kernel sources and, when the digest differs from the one
stored beside the cache, deletes the packages' cached kernels (recompiled on first use, ~1 min once).

Which files count (:func:`kernel_files`), found from the sources rather than listed by hand:

1. modules that import numba, and modules that import a *kernel factory* from them (a function whose
   body calls ``njit``/``jit``, such as ``controllers.base.compile_pair``: ``pid.py`` compiles its
   law through it without importing numba itself);
2. every project module those import, transitively (a kernel may inline a function or freeze a
   module-level constant from any of them).

What is hashed is each file's syntax tree with docstrings removed (:func:`code_digest`), so comments,
docstrings and formatting do not count. Files outside this set (the CLIs' helpers, ``agents/ppo.py``,
``usv_gym/metrics.py``, ...) do not count at all. numba's own check still applies on top: it drops the
kernels *defined* in a file whose size or modification time changed, whatever the edit, but no others.
"""

from __future__ import annotations

import ast
import contextlib
import hashlib
import importlib.util
from pathlib import Path

from .io import atomic_write_text

STAMP = "usv_gym_kernel_sources.sha256"
KERNEL_PACKAGES = ("usv_gym", "controllers", "agents")  # with their subpackages
JIT_NAMES = frozenset({"njit", "jit", "vectorize", "guvectorize", "cfunc", "stencil"})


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


def _modules(dirs: list[Path]) -> dict[str, Path]:
    """Dotted module name → file, for every ``.py`` file directly in ``dirs`` (named from each dir's
    position under the outermost package dir it sits in)."""
    dirs = sorted(set(dirs))
    out: dict[str, Path] = {}
    for d in dirs:
        top = d
        while (top.parent / "__init__.py").is_file() and top.parent in dirs:
            top = top.parent
        prefix = ".".join(d.relative_to(top.parent).parts)
        for f in sorted(d.glob("*.py")):
            out[prefix if f.stem == "__init__" else f"{prefix}.{f.stem}"] = f
    return out


def _parse(source: bytes) -> ast.Module | None:
    try:
        return ast.parse(source)
    except (SyntaxError, ValueError):
        return None


def _scan(name: str, f: Path, tree: ast.Module, modules: dict[str, Path]):
    """One walk over ``tree``: (imports, imports numba?, {top-level function: names it calls}).

    ``imports`` lists (project module, imported name or None) for every import that resolves to a
    project module; ``from pkg import sub`` resolves to the submodule, ``from pkg import value`` to ``pkg``."""
    package = name if f.stem == "__init__" else name.rpartition(".")[0]
    imports: list[tuple[str, str | None]] = []
    numba = False
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            numba |= any(a.name.split(".")[0] == "numba" for a in node.names)
            imports += [(a.name, None) for a in node.names if a.name in modules]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1])
                mod = f"{base}.{node.module}" if node.module else base
            else:
                mod = node.module or ""
                numba |= mod.split(".")[0] == "numba"
            for a in node.names:
                if f"{mod}.{a.name}" in modules:
                    imports.append((f"{mod}.{a.name}", None))
                elif mod in modules:
                    imports.append((mod, a.name))
    calls = {}
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            names = set()
            for c in ast.walk(node):
                if isinstance(c, ast.Call):
                    fn = c.func
                    names.add(fn.id if isinstance(fn, ast.Name) else fn.attr if isinstance(fn, ast.Attribute) else "")
            calls[node.name] = names
    return imports, numba, calls


def _kernel_modules(modules: dict[str, Path], trees: dict[str, ast.Module]) -> set[str]:
    """The kernel modules among ``modules`` (see the module docstring); ``trees`` holds the parsed ones."""
    scans = {m: _scan(m, modules[m], t, modules) for m, t in trees.items()}
    this = Path(__file__).resolve()  # this guard imports numba only for its cache locators
    kernel = {m for m, (_, numba, _) in scans.items() if numba and modules[m].resolve() != this}
    factories: set[tuple[str, str]] = set()
    grown = True
    while grown:  # modules importing a factory define kernels too; a factory may wrap another factory
        grown = False
        for m, (imps, _, calls) in scans.items():
            used = {fn for src, fn in imps if (src, fn) in factories}
            if used and m not in kernel:
                kernel.add(m)
                grown = True
            if m in kernel:
                new = {(m, fn) for fn, names in calls.items() if names & (JIT_NAMES | used)} - factories
                if new:
                    factories |= new
                    grown = True
    todo, seen = sorted(kernel), set(kernel)
    while todo:  # and everything they import
        m = todo.pop()
        for src, _ in scans[m][0] if m in scans else ():
            if src not in seen:
                seen.add(src)
                todo.append(src)
    return seen | (set(modules) - set(trees))  # an unparsable module counts: its bytes are hashed


def kernel_files(dirs: list[Path] | None = None) -> list[Path]:
    """The files whose code can end up in a compiled kernel (see the module docstring), sorted."""
    modules = _modules(package_dirs() if dirs is None else dirs)
    trees = {m: t for m, f in modules.items() if (t := _parse(f.read_bytes())) is not None}
    return sorted(modules[m] for m in _kernel_modules(modules, trees))


def code_digest(source: bytes, tree: ast.Module | None = None) -> bytes:
    """What of a file can change a kernel: its syntax tree without docstrings (comments, docstrings and
    layout dropped); the raw bytes if it does not parse. ``tree`` (parsed from ``source``) is modified."""
    tree = _parse(source) if tree is None else tree
    if tree is None:
        return hashlib.sha256(b"raw\0" + source).digest()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (
            isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef)
            and body
            and isinstance(body[0], ast.Expr)
            and isinstance(body[0].value, ast.Constant)
            and isinstance(body[0].value.value, str)
        ):
            node.body = body[1:] or [ast.Pass()]
    return hashlib.sha256(ast.dump(tree, include_attributes=False).encode()).digest()


def sources_digest(dirs: list[Path]) -> str:
    """sha256 over the names and code (:func:`code_digest`) of the kernel files (:func:`kernel_files`)."""
    modules = _modules(dirs)
    sources = {m: f.read_bytes() for m, f in modules.items()}
    trees = {m: t for m, src in sources.items() if (t := _parse(src)) is not None}
    h = hashlib.sha256()
    for m in sorted(_kernel_modules(modules, trees), key=lambda m: modules[m]):
        f = modules[m]
        h.update(str(f.relative_to(f.parents[1])).encode() + b"\0")
        h.update(code_digest(sources[m], trees.get(m)))
    return h.hexdigest()


def bytes_key(dirs: list[Path]) -> str:
    """sha256 over the names and raw bytes of every ``.py`` file in ``dirs`` (about a millisecond): while
    it is unchanged no source was touched, and :func:`check` need not parse anything."""
    h = hashlib.sha256()
    for d in sorted(set(dirs)):
        for f in sorted(d.glob("*.py")):
            h.update(str(f.relative_to(d.parent)).encode() + b"\0")
            h.update(hashlib.sha256(f.read_bytes()).digest())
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
    """Delete cached kernels whose code may have changed; returns the cache files removed.

    One digest covers all kernel packages (a kernel may inline code from any of them). The stamp beside
    each cache holds that digest and :func:`bytes_key`; when the bytes are unchanged nothing is parsed,
    when only non-code changed (comments, docstrings, files outside :func:`kernel_files`) the stamp is
    renewed and the cache kept. Unwritable locations are skipped: numba then does not write there either.
    """
    dirs = package_dirs() if dirs is None else dirs
    if not dirs:
        return []
    key = bytes_key(dirs)
    digest: str | None = None
    removed: list[Path] = []
    for src in dirs:
        for j, cache in enumerate(cache_dirs(src)):
            if j > 0 and not cache.is_dir():  # numba's first choice (j = 0) is stamped even before it is used
                continue
            stamp = cache / STAMP
            try:
                old = stamp.read_text().split()
            except OSError:
                old = []
            if old[1:2] == [key]:
                continue
            if digest is None:
                digest = sources_digest(dirs)
            try:
                cache.mkdir(exist_ok=True)
                if old[:1] != [digest]:
                    for f in [*cache.glob("*.nbi"), *cache.glob("*.nbc")]:
                        with contextlib.suppress(FileNotFoundError):
                            f.unlink()
                            removed.append(f)
                atomic_write_text(stamp, f"{digest} {key}\n")
            except OSError:
                continue
    return removed
