"""Tests of the evaluation suite (controllers.evaluation, .statistics, .reports) and its CLI."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from PIL import Image
from scipy import stats

import carnav_env  # noqa: F401
from benchmarks.cli import main
from benchmarks.evaluate import EvaluateOptions
from controllers.evaluation import (
    EpisodeResult,
    EpisodeSpec,
    PolicySpec,
    SuiteConfig,
    run_chunk,
    run_suite,
)
from controllers.reports import write_outputs
from controllers.statistics import (
    bootstrap_interval,
    summarise,
    summary_table,
    t_interval,
    wilson_interval,
)


# ------------------------------------------------------------------------ statistics
@pytest.mark.parametrize(("k", "n"), [(0, 10), (3, 10), (10, 10), (1, 1), (57, 200), (199, 200)])
def test_wilson_matches_scipy(k, n):
    ci = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(ci.low, abs=1e-12) and hi == pytest.approx(ci.high, abs=1e-12)
    assert 0.0 <= lo <= k / n <= hi <= 1.0


def test_wilson_edges_and_errors():
    assert wilson_interval(0, 20)[0] == 0.0 and wilson_interval(20, 20)[1] == 1.0
    # hand value: k=5, n=10 -> centre 0.5, half = 1.96/(1+0.384) * sqrt(0.025 + 0.00960)
    half = 1.959964 / 1.3841459 * math.sqrt(0.025 + 1.959964**2 / 400)
    assert wilson_interval(5, 10) == pytest.approx((0.5 - half, 0.5 + half), abs=1e-6)
    assert all(math.isnan(v) for v in wilson_interval(0, 0))
    for k, n in ((3, 2), (-1, 5), (1.5, 3)):
        with pytest.raises(ValueError, match="k="):
            wilson_interval(k, n)


def test_t_interval_quantile_is_scipy_stats_t_bit_for_bit():
    rng = np.random.default_rng(4)
    for n in (2, 3, 5, 17, 200, 1000):
        x = rng.normal(3.0, 2.0, n)
        for conf in (0.9, 0.95, 0.99):
            m, lo, hi = t_interval(x, conf)
            se = x.std(ddof=1) / math.sqrt(n)
            q = stats.t.ppf(0.5 + conf / 2, n - 1)
            assert (lo, hi) == (m - q * se, m + q * se)


def test_t_interval_hand_values():
    # mean 3, s = sqrt(2.5), se = sqrt(0.5), t_{0.975, 4} = 2.7764451
    m, lo, hi = t_interval([1, 2, 3, 4, 5])
    assert m == 3.0
    assert lo == pytest.approx(3 - 2.7764451 * math.sqrt(0.5), abs=1e-6)
    assert hi == pytest.approx(3 + 2.7764451 * math.sqrt(0.5), abs=1e-6)
    m, lo, hi = t_interval([4.0])
    assert m == 4.0 and math.isnan(lo) and math.isnan(hi)
    assert all(math.isnan(v) for v in t_interval([]))
    with pytest.raises(ValueError, match="finite"):
        t_interval([1.0, math.inf])
    with pytest.raises(ValueError, match="confidence"):
        t_interval([1.0, 2.0], confidence=1.0)


def test_bootstrap_is_seeded_and_agrees_with_t_for_the_mean():
    x = np.random.default_rng(1).normal(10.0, 2.0, 400)
    a = bootstrap_interval(x, np.mean, np.random.default_rng(7), n_boot=4000)
    b = bootstrap_interval(x, np.mean, np.random.default_rng(7), n_boot=4000)
    assert a == b
    _, tlo, thi = t_interval(x)
    assert a[0] == pytest.approx(np.mean(x))
    assert a[1] == pytest.approx(tlo, abs=0.05) and a[2] == pytest.approx(thi, abs=0.05)
    med, lo, hi = bootstrap_interval([1.0, 2.0, 3.0, 4.0, 100.0])
    assert med == 3.0 and 1.0 <= lo <= 3.0 <= hi <= 100.0
    assert math.isnan(bootstrap_interval([2.0])[1])
    with pytest.raises(ValueError, match="n_boot"):
        bootstrap_interval(x, n_boot=1)


# ------------------------------------------------------------------------- clearance
def test_segment_distance_hand_values():
    from carnav_env import metrics

    sd = metrics.segment_distance
    assert sd(0, 0, 2, 2, 0, 2, 2, 0) == 0.0  # an X crosses
    assert sd(0, 0, 4, 0, 1, 1, 3, 1) == pytest.approx(1.0)  # parallel, 1 apart
    assert sd(0, 0, 1, 0, 4, 4, 4, -4) == pytest.approx(3.0)  # endpoint to a far segment
    assert sd(0, 0, 1, 0, 2, 1, 3, 2) == pytest.approx(math.sqrt(2.0))  # end to end
    assert sd(0, 0, 0, 0, 3, 4, 3, 4) == pytest.approx(5.0)  # two degenerate points


def test_static_clearance_equals_metrics_min_clearance():
    from carnav_env import metrics
    from carnav_env.config import VehicleParams
    from carnav_env.metrics import min_clearance, obstacle_clearances
    from carnav_env.scenarios import make_scenario

    veh = VehicleParams()
    rng = np.random.default_rng(3)
    fast = metrics.StaticClearance()
    checked = zero = 0
    for k in range(12):
        sc = make_scenario("random", difficulty=k / 11, max_obstacles=16)
        layout = sc.sample(np.random.default_rng(k))
        for walls in (True, False):
            x0, y0, x1, y1 = layout.bounds
            for _ in range(25):
                pose = np.array(
                    [
                        rng.uniform(x0 - 1, x1 + 1),
                        rng.uniform(y0 - 1, y1 + 1),
                        rng.uniform(-np.pi, np.pi),
                    ]
                )
                per_obstacle = obstacle_clearances(pose, layout, veh, walls)  # Python reference
                ref = float(per_obstacle.min())
                assert fast(pose, layout, veh, walls) == pytest.approx(ref, abs=1e-9)
                assert min_clearance(pose, layout, veh, walls) == pytest.approx(ref, abs=1e-9)
                checked += 1
                zero += ref == 0.0
    assert checked == 600 and zero > 20  # overlapping poses are covered too
    empty = make_scenario("empty").sample(np.random.default_rng(0))
    assert fast(np.zeros(3), empty, veh, False) == math.inf


# ----------------------------------------------------------------------------- suite
def test_default_suite_has_paper_scenarios_and_200_random_layouts():
    eps = SuiteConfig().episodes()
    assert eps == SuiteConfig().episodes()
    rand = [e for e in eps if e.group == "random"]
    assert len(rand) >= 200
    assert {e.difficulty for e in rand} == {0.0, 0.25, 0.5, 0.75, 1.0}
    assert len({e.seed for e in rand}) == len(rand)
    assert [e.scenario for e in eps if e.group != "random"] == [
        "paper",
        "paper-detection",
        "experiment-box",
    ]
    assert [e.index for e in eps] == list(range(len(eps)))
    assert all(dict(e.options)["difficulty"] == e.difficulty for e in rand)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"difficulties": (0.0, 1.5)}, r"difficulties=\(0.0, 1.5\) is invalid: \[1.5\]"),
        ({"difficulties": (0.5, 0.5)}, "difficulties=.* is invalid: has duplicates"),
        ({"paper_scenarios": ("nope",)}, r"paper_scenarios=\('nope',\) is invalid: .*known"),
        ({"dynamic_scenarios": ("x",)}, r"dynamic_scenarios=\('x',\) is invalid"),
        ({"layouts_per_difficulty": -1}, "layouts_per_difficulty=-1 is invalid"),
        ({"seed": 1.5}, "seed=1.5 is invalid"),
        ({"paper_scenarios": (), "layouts_per_difficulty": 0}, r"paper_scenarios=\(\) .* empty"),
    ],
)
def test_suite_config_rejects_bad_values(kw, match):
    with pytest.raises(ValueError, match="SuiteConfig." + match):
        SuiteConfig(**kw)


def test_policy_spec_parse(tmp_path):
    fast = "CarNav-fast-v0"
    assert PolicySpec.parse("random", fast) == PolicySpec("random", "random", fast)
    ref = PolicySpec("ref", "potential-field", fast)
    assert PolicySpec.parse("ref=potential-field", fast) == ref
    model = tmp_path / "model.zip"
    model.write_bytes(b"")
    assert PolicySpec.parse(f"{model}@CarNav-v0", fast) == PolicySpec(
        "model", str(model), "CarNav-v0"
    )
    assert PolicySpec.parse(str(model), fast).is_model and not ref.is_model
    with pytest.raises(ValueError, match="no policy name"):
        PolicySpec.parse("x=", fast)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("potental-field", "unknown policy 'potental-field'; accepted: potential-field, "),
        ("missing.zip", "no model file at 'missing.zip'; accepted: potential-field, "),
        ("random@CarNav-v9", "env_id='CarNav-v9' is invalid: known: "),
    ],
)
def test_policy_spec_rejects_a_mistyped_name_or_env_naming_it(text, match):
    """A typo is not a model path: the error names the value and what is accepted."""
    with pytest.raises(ValueError, match=match) as err:
        PolicySpec.parse(text, "CarNav-fast-v0")
    if "env" not in match:
        assert "random" in str(err.value) and "saved model (.zip)" in str(err.value)


def test_evaluate_options_defaults_are_the_suite_defaults():
    opts, suite = EvaluateOptions(), SuiteConfig()
    assert opts.paper_scenarios == suite.paper_scenarios
    assert opts.difficulties == suite.difficulties
    assert opts.layouts_per_difficulty == suite.layouts_per_difficulty
    assert opts.seed == suite.seed


# ------------------------------------------------------------------------- summaries
def _rec(outcome, time=10.0, ratio=1.2, clearance=1.0, group="random", d=0.0, policy="p"):
    return {
        "policy": policy,
        "group": group,
        "difficulty": d,
        "outcome": outcome,
        "time": time,
        "path_ratio": ratio,
        "min_clearance": clearance,
        "decisions_per_second": 100.0,
    }


def test_summarise_hand_computed():
    recs = [
        _rec("success", 10.0, 1.1, 0.5),
        _rec("success", 14.0, 1.3, 1.5),
        _rec("success", 30.0, 1.2, 2.5),
        _rec("collision", 3.0, 0.2, 0.0),
        _rec("timeout", 60.0, 3.0, 4.0),
    ]
    s = summarise(recs)
    assert s["n"] == 5
    assert s["success_rate"] == pytest.approx(0.6)
    assert s["collision_rate"] == pytest.approx(0.2)
    assert s["timeout_rate"] == pytest.approx(0.2)
    assert (s["success_lo"], s["success_hi"]) == pytest.approx(wilson_interval(3, 5))
    assert s["mean_time_to_goal"] == pytest.approx(18.0)  # successes only
    assert s["median_time_to_goal"] == pytest.approx(14.0)
    assert s["path_ratio"] == pytest.approx(1.2)
    assert s["min_clearance_mean"] == pytest.approx(1.7)  # all episodes
    assert s["min_clearance_worst"] == 0.0
    assert s["decisions_per_s"] == pytest.approx(100.0)
    none = summarise([_rec("timeout")])
    assert none["success_rate"] == 0.0 and math.isnan(none["mean_time_to_goal"])
    far = summarise([_rec("success", clearance=math.inf), _rec("success", clearance=math.inf)])
    assert far["min_clearance_worst"] == math.inf and math.isnan(far["min_clearance_mean"])


def test_summarise_reads_episode_results_like_records():
    """One summary for both: ``carnav rollout``'s results and the suite's records."""
    results = [
        EpisodeResult(0, True, False, 12.0, 15.0, 0.8, 12.5, 240, 900.0),
        EpisodeResult(1, False, True, 3.0, 2.0, 0.0, 12.5, 60, 1100.0),
        EpisodeResult(2, False, False, 60.0, 40.0, 2.0, 12.5, 1200, 1000.0),
        EpisodeResult(3, True, False, 20.0, 25.0, 1.1, 12.5, 400, 1000.0),
    ]
    assert [r.outcome for r in results] == ["success", "collision", "timeout", "success"]
    assert results[0].path_ratio == pytest.approx(15.0 / 12.5)
    records = [
        {
            "outcome": r.outcome,
            "time": r.time,
            "path_ratio": r.path_ratio,
            "min_clearance": r.min_clearance,
            "decisions_per_second": r.decisions_per_second,
        }
        for r in results
    ]
    s = summarise(results)
    assert s == summarise(records)
    assert s["success_rate"] == 0.5 and s["collision_rate"] == 0.25
    assert s["mean_time_to_goal"] == pytest.approx(16.0)
    assert s["path_ratio"] == pytest.approx((1.2 + 2.0) / 2)
    assert s["min_clearance_worst"] == 0.0


def test_summary_table_groups():
    recs = [
        _rec("success", group="paper", d=math.nan),
        _rec("success", d=0.0),
        _rec("timeout", d=0.0),
        _rec("collision", d=1.0),
    ]
    rows = summary_table(recs + [dict(r, policy="q") for r in recs])
    groups = [r["group"] for r in rows if r["policy"] == "p"]
    assert groups == ["all", "random", "random d=0", "random d=1", "paper"]
    by = {(r["policy"], r["group"]): r for r in rows}
    assert by["p", "random d=0"]["success_rate"] == 0.5
    assert by["p", "random d=1"]["collision_rate"] == 1.0
    assert by["q", "all"]["n"] == 4


# ------------------------------------------------------------------ running episodes
SMALL = [
    EpisodeSpec(0, "experiment-box", "experiment-box", (), 0),
    EpisodeSpec(1, "random", "random", (("difficulty", 0.0), ("max_distance", 16.0)), 7, 0.0),
    EpisodeSpec(2, "random", "random", (("difficulty", 1.0), ("max_distance", 16.0)), 8, 1.0),
]


def _strip(records):
    """Records without the timing field, NaN made comparable (nan != nan after pickling)."""

    def norm(v):
        return "nan" if isinstance(v, float) and math.isnan(v) else v

    return [{k: norm(v) for k, v in r.items() if k != "decisions_per_second"} for r in records]


def test_suite_is_deterministic_and_chunking_independent():
    ref = PolicySpec("reference", "potential-field")
    rnd = PolicySpec("random", "random")
    a = run_suite([ref, rnd], SMALL, trajectories=[0], chunk_size=3, progress=False)
    b = run_suite([ref, rnd], SMALL, trajectories=[0], chunk_size=1, progress=False)
    assert _strip(a) == _strip(b)
    assert [(r["policy"], r["index"]) for r in a] == [
        (p, i) for p in ("reference", "random") for i in range(3)
    ]
    box = a[0]
    assert box["outcome"] == "success" and box["path"][0] == (0.0, 0.0)
    assert math.dist(box["path"][-1], (16.0, 0.0)) <= 0.5 + 1e-9  # reached within tolerance
    assert box["path_ratio"] == pytest.approx(box["path_length"] / box["straight_distance"])
    assert all(r["path"] is None for r in a if r["index"] != 0)
    for r in a:
        assert r["outcome"] in ("success", "collision", "timeout")
        assert (r["outcome"] == "success") == r["reached"]
        assert r["outcome"] != "timeout" or r["time"] == pytest.approx(60.0)
        assert r["decisions_per_second"] > 0


def test_run_suite_rejects_bad_input():
    with pytest.raises(ValueError, match="no policies"):
        run_suite([], SMALL, progress=False)
    p = PolicySpec("x", "random")
    with pytest.raises(ValueError, match="duplicate"):
        run_suite([p, p], SMALL, progress=False)
    with pytest.raises(ValueError, match="chunk_size"):
        run_suite([p], SMALL, chunk_size=0, progress=False)


def test_outputs_markdown_csv_and_plots(tmp_path):
    recs = run_chunk(PolicySpec("random", "random"), SMALL, trajectories=frozenset({0, 2}))
    recs += run_chunk(
        PolicySpec("reference", "potential-field"), SMALL[:2], trajectories=frozenset({0})
    )
    files = write_outputs(tmp_path, recs, SMALL, {"command": "`test`"})
    md = files["markdown"].read_text()
    assert "| reference | random |" in md and "| random | all |" in md and "`test`" in md
    assert "## Success by difficulty" in md and "| reference | experiment-box | success |" in md
    with files["summary_csv"].open() as fh:
        rows = list(csv.DictReader(fh))
    table = summary_table(recs)
    assert len(rows) == len(table)
    for row, ref in zip(rows, table, strict=True):
        assert (row["policy"], row["group"]) == (ref["policy"], ref["group"])
        for key in ("success_rate", "collision_rate", "timeout_rate", "min_clearance_worst"):
            assert float(row[key]) == pytest.approx(ref[key], rel=1e-5, abs=1e-9)
    with files["episodes_csv"].open() as fh:
        eps = list(csv.DictReader(fh))
    assert [(e["policy"], int(e["index"]), e["outcome"]) for e in eps] == [
        (r["policy"], r["index"], r["outcome"]) for r in recs
    ]
    for key in ("success_plot", "trajectories_plot"):
        img = np.asarray(Image.open(files[key]).convert("L"))
        assert img.shape[0] > 200 and img.shape[1] > 300
        assert img.std() > 5.0  # not a blank canvas


def test_cli_evaluate_end_to_end(tmp_path, capsys):
    args = ["evaluate", "--policy", "random", "--paper-scenarios", "experiment-box"]
    args += ["--difficulties", "0", "--layouts-per-difficulty", "1", "--dynamic-layouts", "0"]
    args += ["--trap-layouts", "1"]
    assert main([*args, "--no-plots", "--no-progress", "--out", str(tmp_path)]) == 0
    assert "random" in capsys.readouterr().out
    md = (tmp_path / "evaluation.md").read_text()
    assert "| random | random | 1 |" in md and "| random | experiment-box | " in md
    assert "## Trap layouts" in md and "| random | trap | 1 |" in md and "| SPL |" in md
    with (tmp_path / "evaluation.csv").open() as fh:
        assert next(csv.reader(fh))[:4] == ["policy", "group", "n", "success_rate"]


def test_cli_evaluate_trap_and_dynamic_seeds_choose_the_layouts(tmp_path):
    # a validation suite takes seeds apart from the reported ones
    args = ["evaluate", "--policy", "random", "--paper-scenarios", "--difficulties"]
    args += ["--dynamic-layouts", "1", "--dynamic-seed", "7", "--trap-layouts", "2"]
    args += ["--trap-seed", "400000", "--no-plots", "--no-progress", "--out", str(tmp_path)]
    assert main(args) == 0
    with (tmp_path / "episodes.csv").open() as fh:
        seeds = {(e["group"], int(e["seed"])) for e in csv.DictReader(fh)}
    assert {s for g, s in seeds if g == "trap"} == {400000, 400001}
    assert {s for g, s in seeds if g != "trap"} == {7}


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--trap-seed", "-1"], "SuiteConfig.trap_seed=-1 is invalid"),
        (["--policy", "x=missing.zip"], "no model file at 'missing.zip'; accepted: "),
        (["--policy", "potental-field"], "unknown policy 'potental-field'; accepted: "),
        (["--paper-scenarios", "nope"], "paper_scenarios=('nope',) is invalid"),
        (["--difficulties", "2"], "difficulties=(2.0,) is invalid"),
        (["--config", "missing.toml"], "--config 'missing.toml': no such file"),
        (["--chunk-size", "0"], "EvaluateOptions.chunk_size=0 is invalid"),
        (["--policy", "random", "--policy", "random"], "duplicate labels"),
    ],
)
def test_cli_evaluate_bad_input_is_one_line_exit_2(args, message, tmp_path, capsys):
    assert main(["evaluate", *args, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("carnav evaluate: error: ") and message in err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_ray_fan_out_matches_local():
    pytest.importorskip("ray")
    pols = [PolicySpec("random", "random"), PolicySpec("reference", "potential-field")]
    eps = SMALL[:2]
    local = run_suite(pols, eps, trajectories=[1], chunk_size=1, progress=False)
    remote = run_suite(
        pols, eps, trajectories=[1], chunk_size=1, ray_address="local", ray_cpus=2, progress=False
    )
    assert _strip(remote) == _strip(local)


@pytest.mark.parametrize(
    ("model_name", "episodes_csv", "label", "groups"),
    [
        ("ppo_random.zip", "episodes.csv", "ppo", ("random",)),
        ("ppo_grid.zip", "grid/ppo_grid_r3/episodes.csv", "ppo_grid", ("random", "trap")),
    ],
)
def test_committed_rl_table_rows_reproduce(model_name, episodes_csv, label, groups):
    """Committed RL episodes re-run to the same outcome (else the table is stale): the first,
    middle and last of each group, plus the first failure of each group."""
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent / "benchmarks" / "results"
    model = root / model_name
    if not model.is_file():
        pytest.skip(f"no committed model {model_name}")
    with (root / episodes_csv).open() as fh:
        rows = list(csv.DictReader(fh))
    picks = []
    for group in groups:
        mine = [r for r in rows if r["policy"] == label and r["group"] == group]
        failed = [r for r in mine if r["outcome"] != "success"]
        picks += [mine[0], mine[len(mine) // 2], mine[-1], *failed[:1]]
    specs = [
        EpisodeSpec(
            int(r["index"]),
            r["group"],
            r["scenario"],
            (("difficulty", float(r["difficulty"])),),
            int(r["seed"]),
            float(r["difficulty"]),
        )
        for r in picks
    ]
    recs = run_chunk(PolicySpec(label, str(model), picks[0]["env_id"]), specs)
    for r, rec in zip(picks, recs, strict=True):
        assert (rec["outcome"], rec["steps"]) == (r["outcome"], int(r["steps"])), (
            "benchmarks/results is stale: re-run the commands in benchmarks/results/README.md"
        )
        assert rec["path_length"] == pytest.approx(float(r["path_length"]), rel=1e-4)
