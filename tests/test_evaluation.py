"""usv_gym.evaluation as a library: a campaign from Python, the controller registry, units by magnitude, the
report written from the numbers and the vessel, and where a run may write (never over committed results)."""

from __future__ import annotations

import csv
import math
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

import controllers
import evaluate
from usv_gym.cli import UsageError
from usv_gym.evaluation import Campaign, ControllerRegistry, outputs, run_campaign
from usv_gym.evaluation.units import quantity, unit_for
from usv_gym.metrics import METRIC_NAMES
from usv_gym.vessels import CYBERSHIP2, DJP_MONOHULL

ROOT = Path(evaluate.__file__).resolve().parent
SHORT = {"horizon": 30.0, "steady_from": 15.0}


def _read(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# ------------------------------------------------------------------------------------------ the library
def test_a_campaign_runs_from_python_in_a_few_lines(tmp_path):
    before = dict(controllers.CONTROLLERS)
    campaign = Campaign(
        scenarios=("random",), controllers=("pid", "aismc-ndo"), seeds=range(100000, 100003), overrides=SHORT
    )
    result = run_campaign(campaign, out=tmp_path / "demo", progress=False, note=None)
    assert [(r["controller"], r["seed"]) for r in result.rows] == [
        (c, s) for c in ("pid", "aismc-ndo") for s in (100000, 100001, 100002)
    ]
    # the summary is the Student-t summary of exactly these rows, and the files hold the same numbers
    iae = [r["iae"] for r in result.rows if r["controller"] == "pid"]
    (row,) = [r for r in result.summary if r["controller"] == "pid" and r["metric"] == "iae"]
    assert row["mean"] == pytest.approx(sum(iae) / 3, rel=1e-12) and row["n"] == 3
    on_disk = _read(tmp_path / "demo" / "metrics.csv")
    assert [float(r["iae"]) for r in on_disk[:3]] == pytest.approx(iae, rel=1e-5)
    assert {"metrics.csv", "summary.csv", "report.md"} <= {p.name for p in (tmp_path / "demo").iterdir()}
    assert "random_boxplots.png" in result.files
    assert controllers.CONTROLLERS == before  # resolving names never registers anything globally


def test_campaign_checks_its_input_and_names_the_parameter():
    with pytest.raises(UsageError, match=r"unknown scenario\(s\) \['moon'\]"):
        Campaign(scenarios=("moon",))
    with pytest.raises(UsageError, match="seeds must be"):
        Campaign(seeds=(-1,))
    with pytest.raises(UsageError, match="threshold must be"):
        Campaign(threshold=-1.0)
    with pytest.raises(UsageError, match=r"unknown controller\(s\) \['lqr'\]"):
        Campaign(controllers=("lqr",)).controller_names(ControllerRegistry())


def test_registry_pickles_and_resolves_the_tuned_gains_from_its_own_file(tmp_path):
    pre = tmp_path / "pretrained"
    pre.mkdir()
    (pre / "tuned_gains.json").write_text('{"gains": {"k": 2.5}, "vessel": "djp-monohull"}')
    registry = ControllerRegistry(pretrained=pre)
    assert not registry.has_rl_smc and registry.names()[-1] == "aismc-ndo-tuned"
    clone = pickle.loads(pickle.dumps(registry))  # what a worker process receives with its task
    ctrl = clone("aismc-ndo-tuned", DJP_MONOHULL)
    assert ctrl.gains.k == 2.5 and ctrl.gains.C == controllers.make("aismc-ndo", DJP_MONOHULL).gains.C
    assert clone.policy_files(["pid", "aismc-ndo-tuned"]) == {"pid": [], "aismc-ndo-tuned": [pre / "tuned_gains.json"]}
    with pytest.raises(UsageError, match="tuned for 'djp-monohull', not 'cybership2'"):
        clone("aismc-ndo-tuned", CYBERSHIP2)
    assert "aismc-ndo-tuned" not in controllers.CONTROLLERS


# ------------------------------------------------------------------------------------------ units
def test_units_follow_the_magnitude():
    assert quantity(0.00605, "m") == "6.05 mm"
    assert quantity(0.0175, "m") == "1.75 cm"
    assert quantity(44.7, "m") == "44.7 m"
    assert quantity(2.15e5, "N") == "215 kN"
    assert quantity(1.5, "N·m") == "1.5 N·m"
    assert quantity(2.0e6, "N·m") == "2 MN·m"
    assert unit_for([217e3, 48.5e3, math.nan], "N") == ("kN", 1e3)
    assert unit_for([5.79, 0.00487], "m") == ("m", 1.0)  # one unit per column: its largest value decides
    assert unit_for([1260.0], "m·s") == ("m·s", 1.0)  # no km·s below 10 km·s
    assert unit_for([0.3], "1/s") == ("1/s", 1.0)


# ------------------------------------------------------------------------------------------ the report
def test_report_for_another_vessel_has_no_paper_vessel_number(tmp_path):
    out = tmp_path / "cs2"
    args = ["--scenarios", "paper-line", "--set", "vessel=cybership2", "--set", "horizon=30", "--set"]
    args += ["steady_from=15", "--controllers", "pid,smc,aismc-ndo", "--study-distances", "5,50"]
    args += ["--study-headings", "0", "--no-figures", "--quiet", "--out", str(out)]
    assert evaluate.main(args) == 0
    report = (out / "report.md").read_text()
    title = report.splitlines()[0]
    assert title == "# Controller comparison: paper-line (cybership2)", title
    for paper_only in ("Paper reproduction", "Table 2", "2.15", "216 kN", "44.7", "kN", "10 m/s", "k = 1 m/s"):
        assert paper_only not in report, paper_only
    thr = 1.0 * CYBERSHIP2.length / DJP_MONOHULL.length  # the threshold scales with the hull: 3.92 cm
    assert f"threshold ({quantity(thr, 'm')}" in report
    # the fixed-time study's distances are the vessel's (5 m and 50 m of the paper vessel, scaled)
    ls = CYBERSHIP2.length / DJP_MONOHULL.length
    assert f"initial distances [{5 * ls:.3g}, {50 * ls:.3g}] m" in report
    # the effort column is in N, as its magnitude asks (CyberShip II's thrust is a few newtons)
    assert "mean abs τu [N]" in report
    rows = _read(out / "metrics.csv")
    assert {r["vessel"] for r in rows} == {"cybership2"}


def test_paper_report_keeps_table2_and_its_sentences_follow_the_numbers(tmp_path):
    out = tmp_path / "p"
    args = ["--scenarios", "paper-line", "--controllers", "pid,smc,aismc-ndo", "--set", "horizon=60", "--set"]
    args += ["steady_from=40", "--no-study", "--no-figures", "--quiet", "--out", str(out)]
    assert evaluate.main(args) == 0
    report = (out / "report.md").read_text()
    assert report.startswith("# Paper reproduction") and "Table 2" in report
    rows = {r["controller"]: r for r in _read(out / "metrics.csv")}
    a, s, p = (float(rows[n]["rmse_ss"]) for n in ("aismc-ndo", "smc", "pid"))
    ranking = "reproduces" if a < s < p else "does NOT reproduce"
    q = [quantity(x, "m") for x in (a, s, p)]
    assert (
        f"RMSE_ss AISMC-NDO {q[0]}, SMC {q[1]}, PID {q[2]} — the paper's ranking AISMC-NDO < SMC < PID {ranking};"
        in report
    )
    drag = DJP_MONOHULL.surge_damping_force(math.hypot(10.0, 1.0))  # paper line: x_d = 10t, y_d = t
    assert f"against {quantity(drag, 'N')} of drag" in report


# ------------------------------------------------------------------------------------------ outputs
def test_only_the_plain_run_goes_to_committed_results_by_default(tmp_path):
    reg = ControllerRegistry()
    assert outputs.default_out(Campaign(), reg, tmp_path) == tmp_path / "results" / "paper"
    # spelling out the defaults is still the plain run
    names = tuple(Campaign().controller_names(reg))
    explicit = Campaign(scenarios=("paper-line", "paper-sine"), seeds=(0,), controllers=names)
    assert outputs.default_out(explicit, reg, tmp_path) == tmp_path / "results" / "paper"
    other = {
        "vessel": Campaign(overrides={"vessel": "cybership2"}),
        "seeds": Campaign(scenarios=("random",), seeds=range(100000, 100100)),
        "seeds 0-9": Campaign(scenarios=("random",), seeds=range(10)),
        "controllers": Campaign(controllers=("pid",)),
        "model": Campaign(model="runs/x"),
        "no study": Campaign(study=False),
    }
    dirs = {k: outputs.default_out(c, reg, tmp_path) for k, c in other.items()}
    for k, d in dirs.items():
        assert d.parent == tmp_path / "runs" / "evaluate", (k, d)
    assert len(set(dirs.values())) == len(dirs)  # different runs, different directories
    assert dirs["vessel"].name == "paper-line+paper-sine__vessel=cybership2"
    assert dirs["seeds"].name == "random__seeds100000-100099"
    # on purpose, the committed directory of the scenarios
    assert outputs.default_out(other["seeds"], reg, tmp_path, update_results=True) == tmp_path / "results" / "random"


def _fake_root(tmp_path, monkeypatch):
    root = tmp_path / "repo"
    committed = root / "results" / "random"
    committed.mkdir(parents=True)
    (committed / "metrics.csv").write_text("committed\n")
    monkeypatch.setattr(evaluate, "ROOT", root)
    return root, committed


SMALL = ["--scenarios", "random", "--seeds", "0-1", "--controllers", "pid", "--set", "horizon=20", "--set"]
SMALL += ["steady_from=10", "--no-figures", "--quiet"]


def test_a_non_default_run_writes_its_own_directory(tmp_path, monkeypatch):
    root, committed = _fake_root(tmp_path, monkeypatch)
    assert evaluate.main(SMALL) == 0
    (made,) = (root / "runs" / "evaluate").iterdir()
    assert made.name == "random__horizon=20__steady_from=10__seeds0-1__pid__no-figures"
    assert len(_read(made / "metrics.csv")) == 2
    assert (committed / "metrics.csv").read_text() == "committed\n"


def test_committed_results_are_written_only_with_update_results(tmp_path, monkeypatch, capsys):
    root, committed = _fake_root(tmp_path, monkeypatch)
    assert evaluate.main([*SMALL, "--out", str(committed)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("evaluate.py: error: --out") and "--update-results" in err and "\n" not in err
    assert (committed / "metrics.csv").read_text() == "committed\n"
    assert not (root / "runs").exists()
    assert evaluate.main([*SMALL, "--update-results"]) == 0  # on purpose: into results/random
    assert len(_read(committed / "metrics.csv")) == 2


def test_report_command_leaves_out_what_does_not_change_the_numbers():
    argv = ["--scenarios", "random", "--out", "/tmp/x", "--quiet", "--backend", "processes", "--workers=2"]
    argv += ["--update-results", "--seeds", "0-3", "--chunk-size", "2", "--resume"]
    assert evaluate.reproduce_command(argv) == "python evaluate.py --scenarios random --seeds 0-3"
    assert evaluate.reproduce_command([]) == "python evaluate.py"


@pytest.mark.slow
def test_plain_run_reproduces_every_committed_paper_file(tmp_path):
    """``python evaluate.py`` (here into a temporary --out) gives results/paper/ byte for byte."""
    out = tmp_path / "paper"
    res = subprocess.run(
        [sys.executable, str(ROOT / "evaluate.py"), "--out", str(out), "--quiet"], capture_output=True, text=True
    )
    assert res.returncode == 0, res.stderr[-2000:]
    committed = sorted(p for p in (ROOT / "results" / "paper").iterdir() if p.is_file())
    assert committed
    for p in committed:
        assert (out / p.name).read_bytes() == p.read_bytes(), p.name


def test_metric_columns_are_the_library_s():
    from usv_gym.evaluation.records import RECORD_KEYS

    header = (ROOT / "results" / "paper" / "metrics.csv").read_text().splitlines()[0]
    assert header.split(",") == list(RECORD_KEYS) and RECORD_KEYS[6:-1] == tuple(METRIC_NAMES)


def test_matrix_keeps_its_committed_directory_for_its_seeds_only(tmp_path, monkeypatch, capsys):
    assert outputs.matrix_out([0, 1, 2], tmp_path) == tmp_path / "results" / "matrix"
    assert outputs.matrix_out([5, 6], tmp_path) == tmp_path / "runs" / "evaluate" / "matrix__seeds5-6"
    root, _ = _fake_root(tmp_path, monkeypatch)
    committed = root / "results" / "matrix"
    assert evaluate.main(["--matrix", "--seeds", "5", "--out", str(committed), "--quiet"]) == 2
    assert "--update-results" in capsys.readouterr().err and not committed.exists()


# ------------------------------------------------------------------------------------------ RL-SMC's numpy inference
def _pendulum_policy(tmp_path, **policy_kwargs):
    """A saved PPO policy on Pendulum-v1 (action bound 2, so the clipping shows) with random, non-trivial weights
    and VecNormalize statistics that are not the identity."""
    import gymnasium as gym
    import numpy as np
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    torch.manual_seed(0)
    venv = VecNormalize(DummyVecEnv([lambda: gym.make("Pendulum-v1")]), norm_reward=False)
    model = PPO("MlpPolicy", venv, seed=3, device="cpu", policy_kwargs=policy_kwargs)
    with torch.no_grad():
        for p in model.policy.parameters():
            p.add_(0.3 * torch.randn_like(p))
    venv.obs_rms.mean = np.array([0.3, -0.2, 1.5])
    venv.obs_rms.var = np.array([0.5, 2.0, 9.0])
    model.save(tmp_path / "model.zip")
    venv.save(tmp_path / "vecnormalize.pkl")
    return tmp_path / "model.zip", tmp_path / "vecnormalize.pkl"


@pytest.mark.parametrize("which", ["shipped", "pendulum-relu"])
def test_numpy_policy_equals_sb3_predict(tmp_path, which):
    """NumpyPolicy (weights read from the SB3 zip, no torch) gives SB3's deterministic predict to 1e-6 on many
    observations (clipped ones included), with the same normalisation, and a row's action whatever the batch."""
    import numpy as np

    from agents.rl_smc import NumpyPolicy, load_inference_policy, pretrained_available

    if which == "shipped":
        if not pretrained_available():
            pytest.skip("no shipped RL-SMC policy")
        files = (ROOT / "agents" / "pretrained" / "model.zip", ROOT / "agents" / "pretrained" / "vecnormalize.pkl")
    else:
        import torch

        files = _pendulum_policy(tmp_path, net_arch=[32, 16], activation_fn=torch.nn.ReLU)
    pol, norm = load_inference_policy(*files, inference="numpy")
    sb3, norm_sb3 = load_inference_policy(*files, inference="sb3")
    assert isinstance(pol, NumpyPolicy) and not isinstance(sb3, NumpyPolicy)
    n_obs = sb3.observation_space.shape[0]
    obs = (np.random.default_rng(1).standard_normal((4000, n_obs)) * 3.0).astype(np.float32)
    x = norm(obs)
    np.testing.assert_array_equal(x, norm_sb3(obs))
    a, _ = pol.predict(x)
    b, _ = sb3.predict(x, deterministic=True)
    assert a.dtype == b.dtype == np.float32 and a.shape == b.shape == (4000, sb3.action_space.shape[0])
    assert np.abs(a - b).max() <= 1e-6 * max(1.0, np.abs(b).max())  # float32 rounding of SB3's sums
    hi = sb3.action_space.high
    assert np.any(np.abs(a) == hi) and np.any(np.abs(a) < hi)  # clipped to the action space, and not
    single = np.stack([pol.predict(row)[0] for row in x[:200]])
    np.testing.assert_array_equal(single, a[:200])  # independent of the batch
    with pytest.raises(ValueError, match="deterministic"):
        pol.predict(x, deterministic=False)


def test_numpy_inference_leaves_to_sb3_what_it_does_not_read(tmp_path):
    """A policy outside what NumpyPolicy evaluates exactly (here gSDE) is loaded by SB3; a corrupt zip gets SB3's
    loader's error (agents.ppo.load_policy), and a bad inference name is a ValueError naming it."""
    from agents.ppo import ConfigError
    from agents.rl_smc import NumpyPolicy, load_inference_policy

    sde = tmp_path / "sde"
    sde.mkdir()
    import gymnasium as gym
    from stable_baselines3 import PPO

    PPO("MlpPolicy", gym.make("Pendulum-v1"), use_sde=True, device="cpu").save(sde / "model.zip")
    pol, _ = load_inference_policy(sde / "model.zip", None, inference="numpy")
    assert not isinstance(pol, NumpyPolicy) and hasattr(pol, "policy")  # SB3's PPO
    bad = tmp_path / "bad.zip"
    bad.write_bytes((sde / "model.zip").read_bytes()[:500])
    for how in ("numpy", "sb3"):
        with pytest.raises(ConfigError, match="not a loadable SB3 PPO model"):
            load_inference_policy(bad, None, inference=how)
    with pytest.raises(ValueError, match="inference must be"):
        load_inference_policy(bad, None, inference="onnx")


def test_an_evaluation_with_rl_smc_does_not_import_torch():
    """The evaluation's RL-SMC runs on numpy: torch (≈ 3 s to import, more for SB3's model) is never imported."""
    from agents.rl_smc import pretrained_available

    if not pretrained_available():
        pytest.skip("no shipped RL-SMC policy")
    code = (
        "import sys\n"
        "from usv_gym.evaluation import ControllerRegistry\n"
        "from usv_gym.evaluation.runner import run_scenario\n"
        "from usv_gym.scenarios import make_scenario\n"
        "run = run_scenario(make_scenario('paper-sine', horizon=5.0), ['rl-smc'], [0], make=ControllerRegistry())\n"
        "assert run.signals[0], 'no RL-SMC signals'\n"
        "print(sorted(m for m in ('torch', 'stable_baselines3') if m in sys.modules))\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip() == "[]"


def test_rl_smc_metrics_are_the_same_with_numpy_and_sb3_inference():
    """The evaluation's numpy RL-SMC and SB3's give the same episode to the 6 digits metrics.csv keeps."""
    import numpy as np

    from agents.rl_smc import RLSMC, pretrained_available
    from usv_gym.evaluation.records import run_records
    from usv_gym.evaluation.runner import run_scenario
    from usv_gym.scenarios import make_scenario

    if not pretrained_available():
        pytest.skip("no shipped RL-SMC policy")
    sc = make_scenario("paper-sine", horizon=40.0, steady_from=20.0)
    rec = {}
    for how in ("numpy", "sb3"):
        run = run_scenario(sc, ["rl-smc"], [0], make=lambda nm, v, how=how: RLSMC(v, inference=how))
        rec[how] = (run_records(run, 1.0)[0], run.state)
    np.testing.assert_allclose(rec["numpy"][1], rec["sb3"][1], rtol=0, atol=1e-5)
    for k in METRIC_NAMES:
        assert float(rec["numpy"][0][k]) == pytest.approx(float(rec["sb3"][0][k]), rel=1e-6, nan_ok=True), k


# ------------------------------------------------------------------------------------------ figures in two processes
def test_figures_drawn_in_two_processes_are_the_bytes_of_one(tmp_path):
    """make_figures split over a forked helper writes the same files, byte for byte and in the report's order, as
    drawing them all in this process."""
    from usv_gym.evaluation import figures

    c = Campaign(
        scenarios=("paper-line", "paper-sine"), controllers=("pid", "aismc-ndo", "paper-literal"),
        overrides={"horizon": 12.0, "steady_from": 6.0}, study_distances=(5.0, 10.0), study_headings=(0.0, 90.0),
    )  # fmt: skip
    res = run_campaign(c, out=tmp_path / "run", progress=False, note=None)
    names = {}
    for k in (1, 2):
        names[k] = figures.make_figures(res.results, res.study, tmp_path / f"p{k}", res.rows, processes=k)
    assert names[1] == names[2] == res.files[3:] and len(names[1]) == 14
    for nm in names[1]:
        one = (tmp_path / "p1" / nm).read_bytes()
        assert (tmp_path / "p2" / nm).read_bytes() == one == (tmp_path / "run" / nm).read_bytes(), nm


def _pid_jobs(tmp_path, fail_in_child=False):
    """Figure jobs that also record which process drew them (and, optionally, fail in any process but this)."""
    import os

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    parent = os.getpid()

    def draw(k):
        def go():
            if fail_in_child and os.getpid() != parent:
                raise RuntimeError("helper failure")
            (tmp_path / f"pid{k}").write_text(str(os.getpid()))
            fig, ax = plt.subplots(figsize=(2, 2))
            ax.plot([0, 1], [0, k])
            return fig

        return go

    return [(f"f{k}.png", 1.0, draw(k)) for k in range(6)]


def test_figure_helper_draws_a_share_and_a_failed_one_is_drawn_again(tmp_path):
    from usv_gym.evaluation import figures

    if figures.figure_processes() < 2:
        pytest.skip("needs fork and two usable cores")
    (tmp_path / "a").mkdir()
    figures.render(_pid_jobs(tmp_path / "a"), tmp_path / "a", processes=2)
    assert len({(tmp_path / "a" / f"pid{k}").read_text() for k in range(6)}) == 2  # two processes drew
    (tmp_path / "b").mkdir()
    figures.render(_pid_jobs(tmp_path / "b", fail_in_child=True), tmp_path / "b", processes=2)
    assert len({(tmp_path / "b" / f"pid{k}").read_text() for k in range(6)}) == 1  # all drawn here in the end
    for k in range(6):
        assert (tmp_path / "b" / f"f{k}.png").read_bytes() == (tmp_path / "a" / f"f{k}.png").read_bytes()


def test_figure_jobs_are_dealt_to_the_lightest_share_in_order():
    from usv_gym.evaluation.figures import split_jobs

    jobs = [(n, w, None) for n, w in zip("abcdef", (1, 3, 3, 2, 2, 2))]
    a, b = split_jobs(jobs, 2)
    assert [j[0] for j in a] == ["a", "c", "e"] and [j[0] for j in b] == ["b", "d", "f"]
    assert split_jobs(jobs, 1) == [jobs]


def _render_in_daemon(out, conn):
    from usv_gym.evaluation import figures

    try:
        figures.render(_pid_jobs(out), out, processes=2)
        conn.send((figures.figure_processes(), "ok"))
    except BaseException as exc:  # reported to the test
        conn.send((None, repr(exc)))


def test_figures_in_a_daemonic_process_are_drawn_there(tmp_path):
    """A daemonic process (a Dask worker's) may not start children: the figures are then all drawn in it."""
    import multiprocessing

    if "fork" not in multiprocessing.get_all_start_methods():
        pytest.skip("needs fork")
    ctx = multiprocessing.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_render_in_daemon, args=(tmp_path, send), daemon=True)
    proc.start()
    procs, msg = recv.recv()
    proc.join()
    assert (procs, msg) == (1, "ok")
    assert len({(tmp_path / f"pid{k}").read_text() for k in range(6)}) == 1
    assert all((tmp_path / f"f{k}.png").stat().st_size > 0 for k in range(6))
