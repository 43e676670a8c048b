"""The kernel-cache guard: an edit to the code of any kernel source drops the cached kernels (which inline
across files); comments, docstrings and files no kernel is built from do not."""

from usv_gym import _cache


def _package(tmp_path):
    """A package shaped like ours: ``core.py`` compiles a kernel that inlines ``dynamics.py``; ``pid.py``
    compiles its law through ``core``'s factory without importing numba; ``ship.py`` is plain Python."""
    src = tmp_path / "pkg"
    (src / "__pycache__").mkdir(parents=True)
    (src / "__init__.py").write_text("")
    (src / "dynamics.py").write_text("X = 1\n")
    (src / "core.py").write_text(
        "from numba import njit\n\nfrom .dynamics import X\n\n\n"
        "def compile_row(row):\n    def kernel(x):\n        return row(x) + X\n\n    return njit(cache=True)(kernel)\n"
    )
    (src / "pid.py").write_text("from .core import compile_row\n\n\ndef pid_row(x):\n    return 2 * x\n")
    (src / "ship.py").write_text('"""Ships a policy."""\n\nN = 3\n')
    return src


def _cached(src):
    files = [src / "__pycache__" / "core.sim_step-95.py311.nbi", src / "__pycache__" / "core.sim_step-95.py311.1.nbc"]
    for f in files:
        f.write_bytes(b"kernel")
    return files


def test_cache_guard_drops_stale_kernels_and_keeps_fresh_ones(tmp_path):
    src = _package(tmp_path)
    stale = _cached(src)
    other = src / "__pycache__" / "dynamics.cpython-311.pyc"
    other.write_bytes(b"bytecode")

    removed = _cache.check([src])  # first look: no stamp, so nothing cached can be trusted
    assert sorted(removed) == sorted(stale) and not any(f.exists() for f in stale) and other.exists()

    _cached(src)  # numba recompiles and caches again
    assert _cache.check([src]) == [] and all(f.exists() for f in stale)  # same sources: cache kept

    (src / "dynamics.py").write_text("X = 2\n")  # an edit in a file the cached kernel inlines
    assert sorted(_cache.check([src])) == sorted(stale)
    assert _cache.check([src]) == []


def test_cache_guard_ignores_comments_docstrings_layout_and_non_kernel_files(tmp_path):
    src = _package(tmp_path)
    _cache.check([src])
    kept = _cached(src)

    (src / "dynamics.py").write_text('"""The dynamics."""\n\n# a comment\nX = (\n    1  # still one\n)\n')
    assert _cache.check([src]) == [] and all(f.exists() for f in kept)
    (src / "core.py").write_text((src / "core.py").read_text().replace("(row):\n", '(row):\n    """Doc."""\n'))
    assert _cache.check([src]) == [] and all(f.exists() for f in kept)
    (src / "ship.py").write_text('"""Ships a policy."""\n\nN = 4\n\n\ndef main():\n    return N\n')  # real code
    assert _cache.check([src]) == [] and all(f.exists() for f in kept)

    (src / "pid.py").write_text((src / "pid.py").read_text().replace("2 * x", "3 * x"))  # law via the factory
    assert sorted(_cache.check([src])) == sorted(kept)
    _cached(src)
    (src / "dynamics.py").write_text("X = 1\nY = 2\n")  # a code edit in the inlined file
    assert sorted(_cache.check([src])) == sorted(kept)


def test_kernel_files_found_from_imports(tmp_path):
    src = _package(tmp_path)
    assert {f.name for f in _cache.kernel_files([src])} == {"core.py", "dynamics.py", "pid.py"}

    (src / "core.py").write_text("from .dynamics import X\n")  # no numba left: nothing is a kernel source
    assert _cache.kernel_files([src]) == []
    (src / "broken.py").write_text("def (:\n")  # unparsable: counted, byte for byte
    assert [f.name for f in _cache.kernel_files([src])] == ["broken.py"]


def test_cache_guard_covers_every_kernel_package():
    dirs = {d.name for d in _cache.package_dirs()}
    assert {"usv_gym", "disturbances", "paths", "controllers", "agents"} <= dirs
    names = {f"{f.parent.name}/{f.name}" for f in _cache.kernel_files()}
    # kernels, and what they inline or freeze: the plant, the disturbances, the paths, every controller
    # law (pid.py and paper_literal.py compile through controllers.base without importing numba), the tuner
    assert {
        "usv_gym/core.py",
        "usv_gym/dynamics.py",
        "usv_gym/actuators.py",
        "disturbances/_kernel.py",
        "paths/_kernel.py",
        "controllers/base.py",
        "controllers/guidance.py",
        "controllers/pid.py",
        "controllers/paper_literal.py",
        "controllers/smc.py",
        "controllers/aismc_ndo.py",
        "controllers/observers.py",
        "agents/gain_tuning.py",
    } <= names
    # no kernel is built from these: editing them keeps the cache (agents/ship.py used to cost ~19 s)
    assert not names & {"agents/ship.py", "agents/ppo.py", "agents/tune_fixed.py", "usv_gym/metrics.py"}
    assert not names & {"usv_gym/rollout.py", "usv_gym/_cache.py", "usv_gym/io.py"}
    # the env layers: agents/gain_tuning.py imports them, but no kernel reads a name of theirs
    assert not names & {"usv_gym/env.py", "usv_gym/vector_env.py", "usv_gym/rendering.py", "agents/rl_smc.py"}


def _copy_packages(tmp_path):
    import shutil

    roots = []
    for d in _cache.package_dirs():
        if (d.parent / "__init__.py").is_file():
            continue  # a subpackage: copied with its package
        dst = tmp_path / d.parent.name / d.name
        shutil.copytree(d, dst, ignore=shutil.ignore_patterns("__pycache__", "pretrained", "configs"))
        roots.append(dst)
    return sorted({p.parent for r in roots for p in r.rglob("__init__.py")})


def test_env_layer_edits_keep_the_cache_and_kernel_constants_drop_it(tmp_path):
    """Code edits in files no kernel reads keep the digest (no ~1 min recompilation); a constant edit in a
    module whose name a jitted body reads changes it (numba froze the old value into the kernel)."""
    dirs = _copy_packages(tmp_path)
    usv = next(d for d in dirs if d.name == "usv_gym")
    before = _cache.sources_digest(dirs)
    for name in ("env.py", "vector_env.py", "rendering.py"):
        with open(usv / name, "a") as f:
            f.write("\nZ = 1\n\n\ndef _added():\n    return Z\n")
        assert _cache.sources_digest(dirs) == before, name
    # a toy package: a jitted body reads consts.G; the kernel module also imports an env module
    src = tmp_path / "toy" / "pkg"
    src.mkdir(parents=True)
    (src / "__init__.py").write_text("")
    (src / "consts.py").write_text("G = 9.81\nUNUSED = 1\n")
    (src / "env.py").write_text("class Env:\n    def step(self):\n        return 0\n")
    (src / "core.py").write_text(
        "from numba import njit\n\nfrom . import consts\nfrom .env import Env\n\n\n"
        "@njit(cache=True)\ndef kernel(x):\n    return x * consts.G\n\n\n"
        "class Core(Env):\n    def run(self, x):\n        return kernel(x)\n"
    )
    digest = _cache.sources_digest([src])
    assert {f.name for f in _cache.kernel_files([src])} == {"core.py", "consts.py"}
    (src / "env.py").write_text("class Env:\n    def step(self):\n        return 1\n")
    assert _cache.sources_digest([src]) == digest
    (src / "consts.py").write_text("G = 9.80665\nUNUSED = 1\n")
    assert _cache.sources_digest([src]) != digest


def test_numba_codegen_settings_are_part_of_the_digest(tmp_path, monkeypatch):
    src = _package(tmp_path)
    monkeypatch.delenv("NUMBA_OPT", raising=False)
    digest, key = _cache.sources_digest([src]), _cache.bytes_key([src])
    monkeypatch.setenv("NUMBA_NUM_THREADS", "1")  # run-time only: no recompilation
    assert _cache.sources_digest([src]) == digest
    monkeypatch.setenv("NUMBA_OPT", "0")
    assert _cache.sources_digest([src]) != digest and _cache.bytes_key([src]) != key


def test_numba_cache_dir_is_stamped_before_numba_fills_it(tmp_path, monkeypatch):
    """With NUMBA_CACHE_DIR set numba caches there first. The guard must stamp that location before numba
    writes to it, or the next process finds fresh kernels without a stamp and deletes them (every kernel
    then compiles twice from a cold start)."""
    from numba.core import config

    src = _package(tmp_path)
    monkeypatch.setattr(config, "CACHE_DIR", str(tmp_path / "numba-cache"))
    first = _cache.cache_dirs(src)[0]
    assert first.is_relative_to(tmp_path / "numba-cache") and not first.exists()

    _cache.check([src])  # first process, before numba compiles anything
    fresh = [first / "core.sim_step-95.py311.nbi", first / "core.sim_step-95.py311.1.nbc"]
    for f in fresh:  # numba compiles and caches into NUMBA_CACHE_DIR
        f.write_bytes(b"kernel")
    assert _cache.check([src]) == [] and all(f.exists() for f in fresh)  # second process keeps them


def test_a_fresh_cache_is_stamped_without_the_digest_and_checked_against_its_snapshot(tmp_path, monkeypatch):
    """A fresh clone's first start has nothing cached to check, so it does not parse the sources (~1 s): it stamps
    a snapshot of them. The first process that finds other bytes digests that snapshot against the sources."""
    src = _package(tmp_path)

    def no_digest(dirs):
        raise AssertionError("the first start computed the sources' digest")

    with monkeypatch.context() as m:
        m.setattr(_cache, "sources_digest", no_digest)
        assert _cache.check([src]) == []  # first process, empty cache
    stamp = (src / "__pycache__" / _cache.STAMP).read_text().split()
    assert stamp == [_cache.PENDING, _cache.bytes_key([src])] and (src / "__pycache__" / _cache.SNAPSHOT).is_file()
    kept = _cached(src)  # numba compiles from those sources
    assert _cache.check([src]) == [] and all(f.exists() for f in kept)  # same bytes: nothing parsed

    (src / "dynamics.py").write_text("# a comment\nX = 1\n")  # no code changed since the snapshot
    assert _cache.check([src]) == [] and all(f.exists() for f in kept)
    assert (src / "__pycache__" / _cache.STAMP).read_text().split()[0] == _cache.sources_digest([src])
    assert not (src / "__pycache__" / _cache.SNAPSHOT).exists()  # digested: the snapshot is no longer needed

    (src / "__pycache__" / _cache.STAMP).unlink()
    for f in kept:
        f.unlink()
    _cache.check([src])  # pending again, then numba caches, then a code edit
    _cached(src)
    (src / "dynamics.py").write_text("X = 2\n")
    assert sorted(_cache.check([src])) == sorted(kept)


def test_a_pending_stamp_without_its_snapshot_drops_the_cache(tmp_path):
    src = _package(tmp_path)
    _cache.check([src])
    kept = _cached(src)
    (src / "__pycache__" / _cache.SNAPSHOT).unlink()  # removed by hand: nothing to check the kernels against
    (src / "dynamics.py").write_text("# a comment\nX = 1\n")
    assert sorted(_cache.check([src])) == sorted(kept)
