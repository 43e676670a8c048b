"""Each equation in one place (issue 12): the generated vessel layout, the shared force terms, one Scaling."""

import ast
import dataclasses
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import usv_gym  # noqa: F401  (registers the env ids)
from controllers.base import GainsBase, vessel_scales
from controllers.smc import SMCGains
from usv_gym import forces, layout
from usv_gym._numba import python_body
from usv_gym.paths import make_path, path_scale
from usv_gym.scaling import Scaling
from usv_gym.scenarios import make_scenario
from usv_gym.vessels import CYBERSHIP2, DJP_MONOHULL, NUMERIC_FIELDS, OTTER, VESSELS, VesselParams

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("usv_gym", "controllers", "agents")


def _sources(packages=PACKAGES):
    for pkg in packages:
        yield from sorted((ROOT / pkg).rglob("*.py"))


# ---------------------------------------------------------------------------------------------- layout


def _distinct_vessel() -> VesselParams:
    """A VesselParams whose every numeric entry is different (bypassing the physical checks, which would
    forbid m11_rb ≠ m22_rb): each field k holds 100 + k (+ 0.5 for a tuple's second element)."""
    v = object.__new__(VesselParams)
    object.__setattr__(v, "name", "distinct")
    object.__setattr__(v, "description", "")
    for k, (name, width) in enumerate(NUMERIC_FIELDS):
        val = 100.0 + k
        object.__setattr__(v, name, val if width == 1 else tuple(val + 0.5 * j for j in range(width)))
    return v


def test_every_field_is_packed_at_its_generated_index():
    v = _distinct_vessel()
    p = layout.pack_vessel(v)
    assert p.shape == (layout.NVP,)
    seen = set()
    for name, width in NUMERIC_FIELDS:
        k = layout.FIELD_INDEX[name]
        np.testing.assert_array_equal(p[k : k + width], np.atleast_1d(getattr(v, name)), err_msg=name)
        seen |= set(range(k, k + width))
    # the derived entries
    M = v.M
    np.testing.assert_allclose(p[layout.VP_MINV : layout.VP_MINV + 9], np.linalg.inv(M).ravel(), rtol=1e-12)
    assert (p[layout.VP_M11], p[layout.VP_M22], p[layout.VP_M32]) == (M[0, 0], M[1, 1], M[2, 1])
    assert p[layout.VP_M23] == v.m23_rb - 0.5 * (v.Y_rdot + v.N_vdot)
    seen |= set(range(layout.VP_MINV, layout.VP_MINV + 9)) | {layout.VP_M11, layout.VP_M22, layout.VP_M23}
    seen.add(layout.VP_M32)
    # the distinct vessel sets wave_block_coefficient > 0, which overrides C_b = ∇/(n L b T), ∇ = m/ρ
    assert v.wave_block_coefficient > 0 and p[layout.VP_CB] == v.wave_block_coefficient
    w = CYBERSHIP2  # no override: the physical value
    assert layout.pack_vessel(w)[layout.VP_CB] == pytest.approx(w.m11_rb / 1025.0 / (w.length * w.beam * w.draft))
    seen.add(layout.VP_CB)
    assert seen == set(range(layout.NVP))  # no gap, no overlap


def test_named_indices_read_their_fields():
    # every VP_<FIELD> constant the kernels read is the generated index of the field it names
    v = _distinct_vessel()
    p = layout.pack_vessel(v)
    by_upper = {name.upper(): name for name, _ in NUMERIC_FIELDS}
    aliases = {"TAUMAX_U": ("tau_max", 0), "TAUMAX_R": ("tau_max", 1), "AFW": ("area_frontal", 0)}
    aliases["ALW"] = ("area_lateral", 0)
    names = [n for n in vars(layout) if n.startswith("VP_") and n[3:] not in ("MINV", "M11", "M22", "M23", "M32", "CB")]
    assert len(names) >= 21
    for n in names:
        key = n[3:]
        field, j = aliases.get(key, (by_upper.get(key), 0))
        assert field is not None, n
        assert p[getattr(layout, n)] == np.atleast_1d(getattr(v, field))[j], n


def test_an_inserted_field_moves_every_later_index_with_it():
    # a new coefficient declared before `length` shifts what follows; readers use the names, so they follow
    fields = list(NUMERIC_FIELDS)
    at = [n for n, _ in fields].index("length")
    grown = layout.layout((*fields[:at], ("K_new", 3), *fields[at:]))
    base = layout.FIELD_INDEX
    for name, _ in fields:
        assert grown[name] == base[name] + (3 if base[name] >= base["length"] else 0), name
    assert grown["NVP"] == base["NVP"] + 3
    with pytest.raises(ValueError, match="duplicate"):
        layout.layout((("a", 1), ("a", 1)))


def test_no_module_numbers_the_vessel_vector_by_hand():
    # indices into the packed vessel vector are bound only in usv_gym/layout.py, and never written as
    # integer literals (vp[i, 32]) anywhere: a copied number would silently read the wrong coefficient
    bad = []
    for f in _sources():
        tree = ast.parse(f.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Assign) and f.name != "layout.py":
                for t in node.targets:
                    for n in ast.walk(t):
                        if isinstance(n, ast.Name) and n.id.lstrip("_").startswith("VP_"):
                            bad.append(f"{f.relative_to(ROOT)}:{node.lineno} assigns {n.id}")
            if isinstance(node, ast.Subscript) and isinstance(node.value, ast.Name) and node.value.id == "vp":
                idx = node.slice.elts[-1] if isinstance(node.slice, ast.Tuple) else node.slice
                if isinstance(idx, ast.Constant) and isinstance(idx.value, int):
                    bad.append(f"{f.relative_to(ROOT)}:{node.lineno} reads vp[..., {idx.value}]")
    assert not bad, bad


def test_the_kernel_cache_guard_counts_the_layout_and_the_dataclass():
    from usv_gym import _cache

    names = {f"{f.parent.name}/{f.name}" for f in _cache.kernel_files()}
    assert {"usv_gym/layout.py", "usv_gym/vessels.py", "usv_gym/forces.py"} <= names


# ---------------------------------------------------------------------------------------------- forces


@pytest.mark.parametrize("vessel", [DJP_MONOHULL, CYBERSHIP2, OTTER], ids=lambda v: v.name)
def test_damping_and_coriolis_follow_skjetne_and_fossen_written_out(vessel):
    # independent of usv_gym.forces: Skjetne et al. (2004) eq. 5 and C(ν) of the lumped M, term by term
    v_ = vessel
    rng = np.random.default_rng(3)
    for _ in range(10):
        u, v, r = rng.normal(0.0, vessel.u_design, 2).tolist() + [rng.normal(0.0, vessel.u_design / vessel.length)]
        D = -np.array(
            [
                [v_.X_u + v_.X_uu * abs(u) + v_.X_uuu * u**2, 0, 0],
                [0, v_.Y_v + v_.Y_vv * abs(v) + v_.Y_rv * abs(r), v_.Y_r + v_.Y_vr * abs(v) + v_.Y_rr * abs(r)],
                [0, v_.N_v + v_.N_vv * abs(v) + v_.N_rv * abs(r), v_.N_r + v_.N_vr * abs(v) + v_.N_rr * abs(r)],
            ]
        )
        np.testing.assert_allclose(vessel.D((u, v, r)), D, rtol=1e-14, atol=0)
        np.testing.assert_allclose(vessel.damping_force((u, v, r)), D @ [u, v, r], rtol=1e-12, atol=1e-12)
        M = vessel.M
        m23 = 0.5 * (M[1, 2] + M[2, 1])  # the symmetrised off-diagonal inertia
        C = np.array([[0, 0, -(M[1, 1] * v + m23 * r)], [0, 0, M[0, 0] * u], [M[1, 1] * v + m23 * r, -M[0, 0] * u, 0]])
        np.testing.assert_allclose(vessel.coriolis_force((u, v, r)), C @ [u, v, r], rtol=1e-12, atol=1e-9)
        assert vessel.surge_damping_force(u) == vessel.D((u, 0.0, 0.0))[0, 0] * u


def test_nominal_diagonal_model_is_the_papers_eq_2():
    m11, m22, m33, d11, d22, d33 = DJP_MONOHULL.nominal_diagonal()
    u, v, r = 3.0, -0.5, 0.02
    cu, cv, cr, du, dv, dr = python_body(forces.diagonal_coriolis_damping)(m11, m22, d11, d22, d33, u, v, r)
    # C(ν)ν = (−m22 v r, m11 u r, (m22 − m11) u v), D ν = (d11 u, d22 v, d33 r)  (paper eq. 2)
    np.testing.assert_allclose([cu, cv, cr], [-1.779e5 * v * r, 1.2e5 * u * r, (1.779e5 - 1.2e5) * u * v], rtol=1e-12)
    np.testing.assert_allclose([du, dv, dr], [2.15e4 * u, 1.47e5 * v, 8.02e6 * r], rtol=1e-12)
    # and the general C(ν)ν of the plant agrees on the diagonal hull
    np.testing.assert_allclose(DJP_MONOHULL.coriolis_force((u, v, r)), [cu, cv, cr], rtol=1e-12)


def test_the_nominal_model_is_written_once():
    # the three row laws call the shared function; none spells the diagonal model's products out
    for rel in ("controllers/smc.py", "controllers/aismc_ndo.py", "controllers/observers.py"):
        src = (ROOT / rel).read_text()
        assert "diagonal_coriolis_damping(" in src, rel
        for pattern in ("m22 * v * r", "(m11 - m22) * u * v", "m11 * u * r"):
            assert pattern not in src, (rel, pattern)


# ---------------------------------------------------------------------------------------------- scaling


@pytest.mark.parametrize("name", sorted(set(VESSELS) - {"paper"}))
def test_every_scaling_entry_point_gives_the_papers_factors_bit_for_bit(name):
    v = VESSELS[name]
    ls, us = v.length / DJP_MONOHULL.length, v.u_design / DJP_MONOHULL.u_design
    expected = (ls, us, ls / us)
    assert Scaling.from_paper(v).factors == expected
    assert path_scale(v) == expected[:2]
    assert vessel_scales(v) == expected
    assert make_scenario("paper-line", vessel=name).scales == expected
    sc = make_scenario("paper-sine", vessel=name)
    assert sc.scaled_initial_state() == (25.0 * ls, 0.0, 0.0, 0.0, 0.0, 0.5 / (ls / us))
    ku, kr = v.tau_max[0] / DJP_MONOHULL.tau_max[0], v.tau_max[1] / DJP_MONOHULL.tau_max[1]
    assert sc.scaled_paper_amplitudes() == (1e4 * ku, 1e2 * ku, 1e3 * kr)
    # the controllers' default-gain scaling: value × λ_L^a × λ_T^b per SI dimension
    g = SMCGains.scaled_to(v)
    for field, (a, b) in SMCGains._DIMS.items():
        assert getattr(g, field) == getattr(SMCGains(), field) * ls**a * (ls / us) ** b, field
    assert issubclass(SMCGains, GainsBase)


def test_scaling_closed_form_and_identity():
    s = Scaling.between("paper", "cybership2")
    assert s.length == pytest.approx(1.255 / 32.0, rel=1e-15)
    assert s.speed == pytest.approx(0.3 / 10.0, rel=1e-15)
    assert s.time == pytest.approx((1.255 / 32.0) / 0.03, rel=1e-15)
    assert s.force == pytest.approx((2.0 / 3.0e5, 1.5 / 2.0e6), rel=1e-15)
    assert s.distance(1.0) == pytest.approx(1.255 / 32.0)  # evaluate's 1 m threshold → L/32
    assert s.dimensional(2.0, 1, -1) == pytest.approx(2.0 * s.speed)  # a speed scales by λ_U
    one = Scaling.between(CYBERSHIP2, CYBERSHIP2)
    assert one.factors == (1.0, 1.0, 1.0) and one.force == (1.0, 1.0)
    assert one.state((40.0, 20.0, 0.3, 1.0, 0.1, 0.5)) == (40.0, 20.0, 0.3, 1.0, 0.1, 0.5)
    with pytest.raises(ValueError, match="vessel must be"):
        Scaling.between("paper", "no-such-hull")
    with pytest.raises(ValueError, match="scaling must end at"):
        make_path("paper-line", CYBERSHIP2, Scaling.from_paper(OTTER))


@pytest.mark.parametrize(
    "vessel,reference",
    [("cybership2", "cybership2"), ("otter", "cybership2"), ("paper", "otter"), ("cybership2", "paper")],
)
def test_path_and_start_point_are_scaled_by_the_same_scaling(vessel, reference):
    # Issue 12: with vessel="cybership2", reference_vessel="cybership2" the paper line was scaled from the paper's
    # vessel but the start point from the reference vessel. Now both are written for the reference vessel and
    # carried by the scenario's one Scaling: undoing it gives the preset's numbers back, for any pair.
    # (lost_distance 40 L: the preset's start is 44.7 m / L_ref off the path, 35.6 L when written for CyberShip II)
    env = gym.make(
        "USVPathTracking-v0", scenario="paper-line", vessel=vessel, reference_vessel=reference, lost_distance=40.0
    )
    _, info = env.reset(seed=0)
    s = Scaling.between(reference, vessel)
    ref, x0 = info["reference"], info["state"]
    np.testing.assert_allclose(ref[2:4] / s.speed, (10.0, 1.0), rtol=1e-12)  # x_d = 10 t, y_d = t
    np.testing.assert_allclose((x0[:2] - ref[:2]) / s.length, (40.0, 20.0), rtol=1e-12)  # X0 = (40, 20, ...)
    # the same geometry in the reference vessel's own lengths and time, whatever the vessel
    t = 37.0
    sc = env.unwrapped.scenario
    path = make_path(sc.path, sc.vessel_params, sc.scaling)
    own = make_path("paper-line", s.reference, Scaling.between(reference, reference))
    np.testing.assert_allclose(path.reference(s.duration(t))[:2] / s.length, own.reference(t)[:2], rtol=1e-12)
    env.close()


def test_reference_vessel_equal_to_the_vessel_scales_nothing():
    env = gym.make(
        "USVPathTracking-v0", scenario="paper-line", vessel="cybership2", reference_vessel="cybership2",
        lost_distance=40.0,
    )  # fmt: skip
    _, info = env.reset(seed=0)
    np.testing.assert_array_equal(info["state"], (40.0, 20.0, 0.0, 0.0, 0.0, 0.0))
    np.testing.assert_array_equal(info["reference"][:4], (0.0, 0.0, 10.0, 1.0))
    assert env.unwrapped.scenario.horizon_s == 200.0
    env.close()


# ---------------------------------------------------------------------------------------------- structure


def _module_name(f: Path) -> str:
    parts = list(f.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _import_graph() -> dict[str, set[str]]:
    """Module → project modules it imports, at any depth of its code (function-local imports included)."""
    files = {_module_name(f): f for f in _sources()}
    graph: dict[str, set[str]] = {}
    for mod, f in files.items():
        pkg = mod if f.name == "__init__.py" else mod.rpartition(".")[0]
        deps = set()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = ".".join(pkg.split(".")[: len(pkg.split(".")) - node.level + 1])
                    src = f"{base}.{node.module}" if node.module else base
                else:
                    src = node.module or ""
                targets = [f"{src}.{a.name}" if f"{src}.{a.name}" in files else src for a in node.names]
            else:
                continue
            for t in targets:
                while t and t not in files:  # `import a.b.c` of a name inside a module: the module
                    t = t.rpartition(".")[0]
                if t and t != mod:
                    deps.add(t)
        graph[mod] = deps
    return graph


def test_the_import_graph_has_no_cycle():
    # Issue 12: controllers/base.py ↔ defaults, disturbances ↔ dynamics were broken by function-local
    # imports; every import (module-level or local) of usv_gym, controllers and agents must now form a DAG.
    graph = _import_graph()
    assert {"usv_gym.dynamics", "usv_gym.disturbances", "controllers.base", "usv_gym.layout"} <= set(graph)
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                raise AssertionError("import cycle: " + " -> ".join([*stack[stack.index(d) :], d]))
            if d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


def test_no_private_numba_option_outside_the_helper():
    # `_nrt` (numba's private reference-counting switch) lives only in usv_gym/_numba.py
    hits = []
    for f in _sources():
        if f.name == "_numba.py" and f.parent.name == "usv_gym":
            continue
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.keyword) and node.arg == "_nrt":
                hits.append(f"{f.relative_to(ROOT)}:{node.value.lineno}")
    assert not hits, hits


@pytest.mark.parametrize(
    "rel",
    [
        "usv_gym/dynamics.py",
        "usv_gym/actuators.py",
        "usv_gym/forces.py",
        "usv_gym/disturbances/_kernel.py",
        "usv_gym/paths/_kernel.py",
        "usv_gym/_post.py",
        "controllers/base.py",
        "controllers/guidance.py",
        "controllers/smc.py",
        "controllers/aismc_ndo.py",
        "controllers/observers.py",
    ],
)
def test_kernels_are_built_through_the_numba_helper(rel):
    # numba's options (cache, error model, inlining, reference counting) are chosen in usv_gym/_numba.py only
    tree = ast.parse((ROOT / rel).read_text())
    calls = [
        n.lineno
        for n in ast.walk(tree)
        if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id in ("njit", "jit")
    ]
    assert not calls, f"{rel} calls njit directly at lines {calls}"


def test_numeric_fields_cover_the_dataclass():
    names = [f.name for f in dataclasses.fields(VesselParams)]
    assert [n for n, _ in NUMERIC_FIELDS] == [n for n in names if n not in ("name", "description")]
    assert dict(NUMERIC_FIELDS)["tau_max"] == 2 and math.isfinite(layout.NVP)


def test_python_side_equations_run_without_numba():
    # VesselParams evaluates the kernels' own force functions in plain Python; that must also work with
    # NUMBA_DISABLE_JIT=1 (how tools/mutate_physics.py runs the physics tests), where no .py_func exists
    import os
    import subprocess
    import sys

    code = (
        "from usv_gym.vessels import CYBERSHIP2 as v; nu = (0.2, -0.05, 0.1); "
        "print(repr((v.D(nu).tolist(), v.damping_force(nu).tolist(), v.coriolis_force(nu).tolist())))"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = {}
    for flag in ("0", "1"):
        env["NUMBA_DISABLE_JIT"] = flag
        run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, cwd=ROOT)
        assert run.returncode == 0, run.stderr
        out[flag] = run.stdout
    assert out["0"] == out["1"]
    D, dnu, _ = ast.literal_eval(out["1"])
    np.testing.assert_allclose(dnu, np.array(D) @ [0.2, -0.05, 0.1], rtol=1e-12)


def test_a_fixed_start_beyond_lost_distance_is_refused_with_the_reason():
    """The preset's start (40, 20) m taken as written for CyberShip II is 35.6 L off its path, beyond
    lost_distance = 20 L: the env says so at reset instead of ending the episode on its first step."""
    env = gym.make("USVPathTracking-v0", scenario="paper-line", vessel="cybership2", reference_vessel="cybership2")
    with pytest.raises(ValueError, match=r"beyond lost_distance = 20 L .*reference_vessel='cybership2'"):
        env.reset(seed=0)
    # the same start with a lost distance beyond it runs (the check is the lost test itself, not a new limit)
    env = gym.make(
        "USVPathTracking-v0", scenario="paper-line", vessel="cybership2", reference_vessel="cybership2",
        lost_distance=40.0, horizon=1.0,
    )  # fmt: skip
    env.reset(seed=0)
    _, _, terminated, _, _ = env.step(np.zeros(2, dtype=np.float32))
    assert not terminated
