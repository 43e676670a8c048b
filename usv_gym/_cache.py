"""Invalidate numba's on-disk kernel cache when, and only when, the code a kernel is built from changes.

numba (``cache=True``) keys a cached kernel on the source file of the function it compiled, but the
kernels here inline helpers from other files: ``sim_step`` (``core.py``) inlines the dynamics
(``dynamics.py``), the disturbances and the paths; the controllers' kernels inline the guidance; the
gain tuner's fused decision kernel binds the controllers' row laws. An edit to ``dynamics.py`` alone
would leave a stale ``sim_step`` in the cache, silently running the old equations. So, before any
kernel is loaded, :func:`check` hashes the kernel sources and, when the digest differs from the one
stored beside the cache, deletes the packages' cached kernels (recompiled on first use, ~1 min once).

Which files count (:func:`kernel_files`), found from the sources rather than listed by hand: only what
can reach a compiled kernel. The roots are what numba compiles: functions decorated with
``njit``/``jit``/..., the arguments of a call to a compiler or to a *kernel factory* (a function whose body
calls one, such as ``controllers.base.compile_pair``; ``pid.py`` compiles its law through it without
importing numba), the factories' bodies, and every top-level function of a module that imports a factory.
From the roots, every module-level name they read is followed, transitively: compiled functions they call
and module-level values (numba freezes globals into a kernel as constants), in whatever module defines
them. Plain Python functions and classes are not followed (they cannot run inside a nopython kernel), so a
kernel module that also imports the env layers (``agents/gain_tuning.py``) does not make ``env.py``,
``vector_env.py`` or ``rendering.py`` count. numba's version and the code-generation ``NUMBA_*`` variables
(:data:`CODEGEN_VARIABLES`) are hashed too.

What is hashed is each file's syntax tree with docstrings removed (:func:`code_digest`), so comments,
docstrings and formatting do not count. Files outside this set (the env layers, the CLIs' helpers,
``agents/ppo.py``, ``usv_gym/metrics.py``, ...) do not count at all. numba's own check still applies on
top: it drops the kernels *defined* in a file whose size or modification time changed, whatever the edit, but no others.
"""

from __future__ import annotations

import ast
import contextlib
import hashlib
import importlib.util
import io
import json
import zipfile
from pathlib import Path

from .io import atomic_write_bytes, atomic_write_text

STAMP = "usv_gym_kernel_sources.sha256"
# A cache's first stamp (nothing cached yet) defers the digest: it holds PENDING and the bytes key, beside a
# snapshot of the sources the kernels will be compiled from; the first process that finds other bytes
# digests the snapshot and the sources then (a first start spends ~1 s less).
PENDING = "pending"
SNAPSHOT = "usv_gym_kernel_sources.zip"
_SNAPSHOT_INDEX = "__paths__.json"
KERNEL_PACKAGES = ("usv_gym", "controllers", "agents")  # with their subpackages
CODEGEN_VARIABLES = (
    "NUMBA_OPT",
    "NUMBA_CPU_NAME",
    "NUMBA_CPU_FEATURES",
    "NUMBA_BOUNDSCHECK",
    "NUMBA_DISABLE_JIT",
    "NUMBA_LOOP_VECTORIZE",
    "NUMBA_SLP_VECTORIZE",
    "NUMBA_ENABLE_AVX",
    "NUMBA_DEBUGINFO",
    "NUMBA_DISABLE_INTEL_SVML",
    "NUMBA_FASTMATH",
)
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


def _package_of(name: str, f: Path) -> str:
    return name if f.stem == "__init__" else name.rpartition(".")[0]


class _Module:
    """What the guard needs of one parsed module: its import bindings, its top-level statements by the names
    they bind, and whether it imports numba."""

    def __init__(self, name: str, f: Path, tree: ast.Module, modules: dict[str, Path]):
        self.name, self.numba = name, False
        self.imports: dict[str, tuple[str, str | None]] = {}  # local name → (project module, name or None)
        self.defs: dict[str, list[ast.AST]] = {}  # top-level name → the statements that bind it
        self.body: list[ast.AST] = []  # top-level statements (inside if/try blocks too)
        package = _package_of(name, f)
        todo = list(tree.body)
        while todo:
            node = todo.pop(0)
            if isinstance(node, (ast.If, ast.Try, ast.With)):
                todo[:0] = [*node.body, *getattr(node, "orelse", []), *getattr(node, "finalbody", [])]
                for h in getattr(node, "handlers", []):
                    todo[:0] = h.body
                continue
            self.body.append(node)
            if isinstance(node, ast.Import):
                for a in node.names:
                    self.numba |= a.name.split(".")[0] == "numba"
                    if a.asname and a.name in modules:
                        self.imports[a.asname] = (a.name, None)
                    elif a.name.split(".")[0] in modules:
                        self.imports[a.name.split(".")[0]] = (a.name.split(".")[0], None)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    parts = package.split(".")
                    base = ".".join(parts[: len(parts) - node.level + 1])
                    mod = f"{base}.{node.module}" if node.module else base
                else:
                    mod = node.module or ""
                    self.numba |= mod.split(".")[0] == "numba"
                for a in node.names:
                    local = a.asname or a.name
                    if f"{mod}.{a.name}" in modules:
                        self.imports[local] = (f"{mod}.{a.name}", None)
                    elif mod in modules and a.name != "*":
                        self.imports[local] = (mod, a.name)
            for t in _bound_names(node):
                self.defs.setdefault(t, []).append(node)


def _bound_names(node: ast.AST) -> list[str]:
    if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
        return [node.name]
    targets = []
    if isinstance(node, ast.Assign):
        targets = node.targets
    elif isinstance(node, (ast.AnnAssign, ast.AugAssign)):
        targets = [node.target]
    return [n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)]


def _references(node: ast.AST) -> set[tuple[str, ...]]:
    """Dotted names read in ``node``: ``x`` → ("x",), ``mod.sub.f`` → ("mod", "sub", "f")."""
    out = set()
    for n in ast.walk(node):
        if isinstance(n, ast.Attribute):
            parts, x = [], n
            while isinstance(x, ast.Attribute):
                parts.append(x.attr)
                x = x.value
            if isinstance(x, ast.Name):
                out.add((x.id, *reversed(parts)))
        elif isinstance(n, ast.Name):
            out.add((n.id,))
    return out


def _resolve(mod: _Module, dotted: tuple[str, ...], modules: dict[str, Path]) -> tuple[str, str | None] | None:
    """The (module, top-level name) a dotted name read in ``mod`` refers to, or None (builtin, local, foreign)."""
    head = dotted[0]
    if head in mod.imports:
        m, name = mod.imports[head]
        rest = list(dotted[1:])
        if name is not None:
            return m, name
        while rest and f"{m}.{rest[0]}" in modules:  # pkg.sub.f: descend through submodules
            m = f"{m}.{rest.pop(0)}"
        return (m, rest[0]) if rest else (m, None)
    if head in mod.defs:
        return mod.name, head
    return None


def _jit_names(mod: _Module) -> set[str]:
    """Names through which ``mod`` reaches numba's compilers (``njit``, ``numba.njit``, ``nb.jit``...)."""
    return set(JIT_NAMES) if mod.numba else set()


def _uses(node: ast.AST, names: set[str], factories: set[tuple[str, str]], mod, modules) -> bool:
    """Does ``node`` call or decorate with a numba compiler (when ``mod`` imports numba) or a kernel factory?"""
    for n in ast.walk(node):
        target = n.func if isinstance(n, ast.Call) else n if isinstance(n, (ast.Name, ast.Attribute)) else None
        if target is None:
            continue
        last = target.id if isinstance(target, ast.Name) else target.attr if isinstance(target, ast.Attribute) else ""
        if last in names:
            return True
        if isinstance(n, ast.Call):
            refs = _references(target)
            for r in refs:
                hit = _resolve(mod, r, modules)
                if hit in factories:
                    return True
    return False


def _calls_in(body: list[ast.AST], names: set[str], mod, modules) -> tuple[bool, set]:
    """For the calls in ``body`` (nested ones included): whether any of them names a compiler in ``names``
    anywhere in it, and the (module, name) pairs their callees resolve to. :func:`_uses` on each call, read
    once: each node under a call is visited once (under its outermost call)."""
    under: list[ast.AST] = []
    stack = list(body)
    while stack:
        n = stack.pop()
        if isinstance(n, ast.Call):
            under.extend(ast.walk(n))
        else:
            stack.extend(ast.iter_child_nodes(n))
    compiler = False
    callees: set = set()
    for n in under:
        target = n.func if isinstance(n, ast.Call) else n if isinstance(n, (ast.Name, ast.Attribute)) else None
        if target is None:
            continue
        last = target.id if isinstance(target, ast.Name) else target.attr if isinstance(target, ast.Attribute) else ""
        if last in names:
            compiler = True
        if isinstance(n, ast.Call):
            for r in _references(target):
                hit = _resolve(mod, r, modules)
                if hit is not None:
                    callees.add(hit)
    return compiler, callees


def _kernel_modules(modules: dict[str, Path], trees: dict[str, ast.Module]) -> set[str]:
    """The modules whose code can end up in a compiled kernel (see the module docstring)."""
    this = Path(__file__).resolve()  # this guard imports numba only for its cache locators
    mods = {m: _Module(m, modules[m], t, modules) for m, t in trees.items() if modules[m].resolve() != this}
    # kernel factories: top-level functions whose body calls a numba compiler or another factory (in :func:`_uses`'
    # terms: some call in the body names a compiler, or calls a factory). What each function's calls name is
    # read once; the factories are then the least fixed point over those sets (a factory makes its callers ones).
    candidates: list[tuple[tuple[str, str], set]] = []
    factories: set[tuple[str, str]] = set()
    for m, mod in mods.items():
        jn = _jit_names(mod)
        for node in mod.body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                # the body, not the decorators: a function compiled itself is a kernel, not a factory
                compiler, callees = _calls_in(node.body, jn, mod, modules)
                if compiler:
                    factories.add((m, node.name))
                else:
                    candidates.append(((m, node.name), callees))
    grown = True
    while grown:
        grown = False
        for key, callees in candidates:
            if key not in factories and not callees.isdisjoint(factories):
                factories.add(key)
                grown = True
    # roots: what numba compiles. A function decorated with a compiler (at any depth), the arguments of a call
    # to a compiler or a factory (and the local functions they name), the factories themselves (their bodies
    # build the kernels and their closures are frozen in), and, in a module that imports a factory without a
    # visible call, every top-level function (it may hand any of them over)
    todo: list[tuple[str, str | None]] = []
    roots: list[tuple[str, ast.AST]] = []
    for m, mod in mods.items():
        jn = _jit_names(mod)
        nodes = list(ast.walk(trees[m]))  # walked once, read twice
        local_defs: dict[str, list[ast.AST]] = {}
        for n in nodes:
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)):
                local_defs.setdefault(n.name, []).append(n)
        imports_factory = any(v in factories for v in mod.imports.values())
        for n in nodes:
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)):
                if (m, n.name) in factories and n in mod.body:
                    roots.append((m, n))
                elif any(_uses(d, jn, factories, mod, modules) for d in n.decorator_list):
                    roots.append((m, n))
                elif imports_factory and n in mod.body:
                    roots.append((m, n))
            elif isinstance(n, ast.Call) and _uses(
                ast.Call(func=n.func, args=[], keywords=[]), jn, factories, mod, modules
            ):
                for a in [*n.args, *(k.value for k in n.keywords)]:
                    roots.append((m, a))
                    if isinstance(a, ast.Name):
                        roots += [(m, d) for d in local_defs.get(a.id, [])]
    seen_nodes: set[int] = set()
    included: set[str] = set()

    def visit(m: str, node: ast.AST) -> None:
        if id(node) in seen_nodes:
            return
        seen_nodes.add(id(node))
        included.add(m)
        for r in _references(node):
            hit = _resolve(mods[m], r, modules)
            if hit is not None:
                todo.append(hit)

    root_ids = {id(node) for _, node in roots}
    for m, node in roots:
        visit(m, node)
    done: set[tuple[str, str | None]] = set()
    while todo:  # every name a kernel reads (functions it calls, constants numba freezes), transitively
        m, name = todo.pop()
        if (m, name) in done:
            continue
        done.add((m, name))
        if m not in mods or name is None:
            if m not in mods:
                included.add(m)  # unparsable: counted
            continue
        mod = mods[m]
        for node in mod.defs.get(name, []):
            # a plain Python function or class cannot run inside a kernel (nopython mode): only compiled
            # functions, factories and module-level values (frozen into kernels as constants) are followed
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and id(node) not in root_ids:
                continue
            if isinstance(node, ast.ClassDef):
                continue
            visit(m, node)
        if name in mod.imports and name not in mod.defs:  # a re-export
            todo.append(mod.imports[name])
        elif name not in mod.defs and f"{m}.{name}" in modules:
            todo.append((f"{m}.{name}", None))
    # a package's __init__ is run before its submodules: count it when one of its submodules is counted
    return included | (set(modules) - set(trees))  # an unparsable module counts: its bytes are hashed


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


def numba_settings() -> bytes:
    """What else changes compiled code: numba's version and the ``NUMBA_*`` environment variables that change
    code generation (:data:`CODEGEN_VARIABLES`; not the run-time ones such as ``NUMBA_NUM_THREADS``, which
    processes of one run set differently)."""
    import os

    try:
        from importlib.metadata import version

        nb = version("numba")
    except Exception:  # numba's metadata missing: the kernels cannot be cached either
        nb = "?"
    env = [(k, os.environ.get(k)) for k in CODEGEN_VARIABLES]
    return repr((nb, env)).encode()


def sources_digest(dirs: list[Path]) -> str:
    """sha256 over the names and code (:func:`code_digest`) of the kernel files (:func:`kernel_files`)."""
    modules = _modules(dirs)
    return _digest(modules, {m: f.read_bytes() for m, f in modules.items()})


def _digest(modules: dict[str, Path], sources: dict[str, bytes]) -> str:
    """:func:`sources_digest` of the modules' given sources (the files now, or a :func:`_write_snapshot`)."""
    trees = {m: t for m, src in sources.items() if (t := _parse(src)) is not None}
    h = hashlib.sha256(numba_settings() + b"\0")
    for m in sorted(_kernel_modules(modules, trees), key=lambda m: modules[m]):
        f = modules[m]
        h.update(str(f.relative_to(f.parents[1])).encode() + b"\0")
        h.update(code_digest(sources[m], trees.get(m)))
    return h.hexdigest()


def _snapshot_blob(dirs: list[Path]) -> bytes:
    """The sources of every module in ``dirs``, with their paths, as a zip archive (in memory)."""
    modules = _modules(dirs)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        z.writestr(_SNAPSHOT_INDEX, json.dumps({m: str(f) for m, f in modules.items()}))
        for m, f in modules.items():
            z.writestr(m, f.read_bytes())
    return buf.getvalue()


def _snapshot_digest(path: Path) -> str | None:
    """:func:`sources_digest` of the sources a snapshot holds; None if it is missing or unreadable."""
    try:
        with zipfile.ZipFile(path) as z:
            modules = {m: Path(f) for m, f in json.loads(z.read(_SNAPSHOT_INDEX)).items()}
            sources = {m: z.read(m) for m in modules}
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None
    return _digest(modules, sources)


def bytes_key(dirs: list[Path]) -> str:
    """sha256 over the names and raw bytes of every ``.py`` file in ``dirs`` (about a millisecond): while
    it is unchanged no source was touched, and :func:`check` need not parse anything."""
    h = hashlib.sha256(numba_settings() + b"\0")
    for d in sorted(set(dirs)):
        for f in sorted(d.glob("*.py")):
            h.update(str(f.relative_to(d.parent)).encode() + b"\0")
            h.update(hashlib.sha256(f.read_bytes()).digest())
    return h.hexdigest()


def cache_dirs(src: Path) -> list[Path]:
    """Where numba may keep the cache of kernels defined in ``src``, numba's first choice first: the
    ``NUMBA_CACHE_DIR`` location when that is set (numba then uses it before the tree), else the in-tree
    ``__pycache__``; then the others it falls back to when its choice is not writable. The first one is
    stamped before numba writes to it, so a second process does not mistake its fresh cache for a stale one."""
    out = [src / "__pycache__"]
    with contextlib.suppress(Exception):  # numba's locators are internal API: losing them costs only this guard
        from numba.core import caching, config

        sub = caching._CacheLocator.get_suitable_cache_subpath(str(src / "__init__.py"))
        if config.CACHE_DIR:
            out.insert(0, Path(config.CACHE_DIR) / sub)
        out.append(Path(caching.AppDirs(appname="numba", appauthor=False).user_cache_dir) / sub)
    return out


def check(dirs: list[Path] | None = None) -> list[Path]:
    """Delete cached kernels whose code may have changed; returns the cache files removed.

    One digest covers all kernel packages (a kernel may inline code from any of them). The stamp beside
    each cache holds that digest and :func:`bytes_key`; when the bytes are unchanged nothing is parsed,
    when only non-code changed (comments, docstrings, files outside :func:`kernel_files`) the stamp is
    renewed and the cache kept. A location with no stamp and no cached kernel (a fresh clone) is stamped
    :data:`PENDING` with a snapshot of the sources instead of their digest: there is nothing to delete yet,
    and the digest is computed only once the bytes change (of the snapshot, against the sources then).
    Unwritable locations are skipped: numba then does not write there either.
    """
    dirs = package_dirs() if dirs is None else dirs
    if not dirs:
        return []
    key = bytes_key(dirs)
    digest: str | None = None
    blob: bytes | None = None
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
            kernels = [*cache.glob("*.nbi"), *cache.glob("*.nbc")]
            try:
                if not old and not kernels:  # nothing to check against yet: defer the digest
                    blob = _snapshot_blob(dirs) if blob is None else blob
                    cache.mkdir(parents=True, exist_ok=True)
                    atomic_write_bytes(cache / SNAPSHOT, blob)  # before the stamp that refers to it
                    atomic_write_text(stamp, f"{PENDING} {key}\n")
                    continue
                if digest is None:
                    digest = sources_digest(dirs)
                was = _snapshot_digest(cache / SNAPSHOT) if old[:1] == [PENDING] else old[0] if old else None
                cache.mkdir(parents=True, exist_ok=True)
                if was != digest:
                    for f in kernels:
                        with contextlib.suppress(FileNotFoundError):
                            f.unlink()
                            removed.append(f)
                atomic_write_text(stamp, f"{digest} {key}\n")
                with contextlib.suppress(FileNotFoundError):
                    (cache / SNAPSHOT).unlink()
            except OSError:
                continue
    return removed
