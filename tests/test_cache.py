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
        "def compile_row(row):\n    return njit(cache=True)(row)\n"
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
        "usv_gym/vessels.py",
        "disturbances/_kernel.py",
        "disturbances/__init__.py",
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
