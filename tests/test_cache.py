"""The kernel-cache guard: an edit to any kernel source drops the cached kernels, which inline across files."""

from usv_gym import _cache


def test_cache_guard_drops_stale_kernels_and_keeps_fresh_ones(tmp_path):
    src = tmp_path / "pkg"
    (src / "__pycache__").mkdir(parents=True)
    (src / "__init__.py").write_text("")
    (src / "dynamics.py").write_text("X = 1\n")
    stale = [src / "__pycache__" / "core.sim_step-95.py311.nbi", src / "__pycache__" / "core.sim_step-95.py311.1.nbc"]
    for f in stale:
        f.write_bytes(b"old kernel")
    other = src / "__pycache__" / "dynamics.cpython-311.pyc"
    other.write_bytes(b"bytecode")

    removed = _cache.check([src])  # first look: no stamp, so nothing cached can be trusted
    assert sorted(removed) == sorted(stale) and not any(f.exists() for f in stale) and other.exists()

    for f in stale:  # numba recompiles and caches again
        f.write_bytes(b"new kernel")
    assert _cache.check([src]) == [] and all(f.exists() for f in stale)  # same sources: cache kept

    (src / "dynamics.py").write_text("X = 2\n")  # an edit in a file the cached kernel inlines
    assert sorted(_cache.check([src])) == sorted(stale)
    assert _cache.check([src]) == []


def test_cache_guard_covers_every_kernel_package():
    dirs = {d.name for d in _cache.package_dirs()}
    assert {"usv_gym", "disturbances", "paths", "controllers", "agents"} <= dirs
