"""The ``carnav`` command line: bad input is one line and exit status 2, for every subcommand.

Runs :func:`benchmarks.cli.main` in this process (the import law, which needs fresh
interpreters, is in ``test_imports.py``). ``carnav evaluate`` and ``carnav train`` have
their own bad-input cases in ``test_evaluate.py`` and ``test_rl.py``.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import pytest

from benchmarks import cli
from benchmarks.cli import SUBCOMMANDS, build_parser, command_of, main
from benchmarks.options import (
    UsageError,
    add_dataclass_arguments,
    cli_field,
    dataclass_from_args,
    parse_key_values,
)

ROOT = Path(__file__).resolve().parent.parent
PPO_ZIP = ROOT / "benchmarks" / "results" / "ppo_random.zip"


def one_line_error(capsys, sub: str) -> str:
    err = capsys.readouterr().err
    assert err.startswith(f"carnav {sub}: error: "), err
    assert err.count("\n") == 1 and "Traceback" not in err
    return err


BAD_INPUT = [
    ("rollout", ["--scenario", "nope"], "unknown scenario 'nope'; known: ['crossing', "),
    ("rollout", ["--policy", "nope.zip"], "no model file at 'nope.zip'; accepted: potential-f"),
    ("rollout", ["--policy", "potental-field"], "unknown policy 'potental-field'; accepted: "),
    ("rollout", ["--config", "missing.toml"], "--config 'missing.toml': no such file"),
    ("rollout", ["--config", "."], "--config '.': is a folder, not a file"),
    ("rollout", ["--episodes", "0"], "RolloutOptions.episodes=0 is invalid: must be an integer"),
    ("rollout", ["--record-every", "0"], "RolloutOptions.record_every=0 is invalid"),
    ("rollout", ["--env-id", "Nope-v0"], "--env-id 'Nope-v0': not a registered env id; known: "),
    ("rollout", ["--scenario-option", "difficulty"], "'difficulty': expected KEY=VALUE"),
    (
        "rollout",
        ["--scenario", "random", "--scenario-option", "nope=1"],
        "bad setting for scenario 'random'",
    ),
    ("rollout", ["--record", "no/such/dir/x.rrd"], "--record 'no/such/dir/x.rrd': the folder"),
    ("rollout", ["--json", "no/such/dir/x.json"], "--json 'no/such/dir/x.json': the folder"),
    ("hw", ["--replay", "missing.raw"], "--replay 'missing.raw': no such file"),
    ("hw", ["--config", "missing.toml"], "--config 'missing.toml': no such file"),
    ("hw", ["--emulate", "--scenario", "nope"], "unknown scenario 'nope'; known: "),
    ("hw", ["--emulate", "--policy", "nope"], "unknown policy 'nope'; accepted: potential-field"),
    ("hw", ["--speedup", "0"], "HwOptions.speedup=0.0 is invalid: must be a finite number > 0"),
    ("hw", ["--max-time", "-1"], "HwOptions.max_time=-1.0 is invalid"),
    ("detection", ["--spurious", "-1"], "DetectionOptions.spurious=-1 is invalid"),
    ("bench", ["--json", "no/such/dir/b.json"], "--json 'no/such/dir/b.json': the folder"),
]


@pytest.mark.parametrize(("sub", "args", "message"), BAD_INPUT)
def test_bad_input_is_one_line_naming_the_value_exit_2(sub, args, message, capsys, tmp_path):
    assert main([sub, *args]) == 2
    assert message in one_line_error(capsys, sub)


def test_bad_config_contents_name_the_setting(tmp_path, capsys):
    bad_key = tmp_path / "bad.toml"
    bad_key.write_text("[lidar]\nn_beam = 3\n")
    assert main(["rollout", "--config", str(bad_key)]) == 2
    assert "n_beam" in one_line_error(capsys, "rollout")
    bad_value = tmp_path / "value.toml"
    bad_value.write_text("[lidar]\nn_beams = -3\n")
    assert main(["rollout", "--config", str(bad_value)]) == 2
    assert "n_beams=-3 is invalid" in one_line_error(capsys, "rollout")
    bad_syntax = tmp_path / "syntax.toml"
    bad_syntax.write_text("[lidar\n")
    assert main(["rollout", "--config", str(bad_syntax)]) == 2
    one_line_error(capsys, "rollout")


def test_hw_replay_of_a_file_that_is_not_a_raw_log(tmp_path, capsys):
    junk = tmp_path / "junk.raw"
    junk.write_bytes(b"not a log at all")
    assert main(["hw", "--replay", str(junk)]) == 2
    assert "is not a carnav raw log" in one_line_error(capsys, "hw")


def test_argparse_errors_keep_argparse_format(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["rollout", "--episodes", "x"])
    assert exc.value.code == 2
    assert "carnav rollout: error: argument --episodes: invalid int value: 'x'" in (
        capsys.readouterr().err
    )
    with pytest.raises(SystemExit):
        main(["detection", "--which", "nope"])
    assert "argument --which: invalid choice: 'nope'" in capsys.readouterr().err


@pytest.mark.parametrize("where", ["before", "after"])
def test_debug_shows_the_traceback(where):
    args = ["rollout", "--scenario", "nope"]
    args = ["--debug", *args] if where == "before" else [*args, "--debug"]
    with pytest.raises(UsageError, match="unknown scenario 'nope'") as exc:
        main(args)
    assert isinstance(exc.value.__cause__, ValueError)


def test_a_real_bug_keeps_its_traceback(monkeypatch):
    import controllers.evaluation

    def broken(*a, **kw):
        raise ValueError("a bug inside the episode loop")

    monkeypatch.setattr(controllers.evaluation, "run_episode", broken)
    with pytest.raises(ValueError, match="a bug inside"):
        main(["rollout", "--scenario", "empty"])


# ------------------------------------------------------------------- missing extras
def block(monkeypatch, *packages: str) -> None:
    """Make ``import <package>`` fail as if it were not installed (and drop what cached it)."""
    cached = (*packages, "controllers.rl", "controllers.callbacks")
    for name in list(sys.modules):
        if any(name == p or name.startswith(p + ".") for p in cached):
            monkeypatch.delitem(sys.modules, name)
    for p in packages:
        monkeypatch.setitem(sys.modules, p, None)


def test_train_without_the_rl_extra_names_it(monkeypatch, capsys, tmp_path):
    block(monkeypatch, "stable_baselines3")
    args = ["train", "--scenario", "empty", "--no-curriculum", "--timesteps", "64"]
    assert main([*args, "--out", str(tmp_path)]) == 2
    err = one_line_error(capsys, "train")
    assert "stable_baselines3 is missing: install the 'rl' extra: pip install -e \".[rl]\"" in err
    assert not any(tmp_path.iterdir())


def test_model_policy_without_torch_names_the_rl_extra(monkeypatch, capsys):
    block(monkeypatch, "torch", "stable_baselines3")
    assert main(["rollout", "--scenario", "empty", "--policy", str(PPO_ZIP)]) == 2
    err = one_line_error(capsys, "rollout")
    assert f"policy {str(PPO_ZIP)!r} is a saved model" in err and "torch is not installed" in err
    assert "install the 'rl' extra" in err


def test_ray_without_the_ray_extra_names_it(monkeypatch, capsys, tmp_path):
    block(monkeypatch, "ray")
    args = ["evaluate", "--policy", "random", "--paper-scenarios", "empty", "--difficulties"]
    args += ["--dynamic-layouts", "0", "--ray", "local", "--no-progress", "--out", str(tmp_path)]
    assert main(args) == 2
    assert "ray is missing: install the 'ray' extra" in one_line_error(capsys, "evaluate")


def test_bench_skips_a_module_whose_extra_is_missing(monkeypatch, capsys):
    block(monkeypatch, "stable_baselines3")
    assert main(["bench", "--only", "speed.training"]) == 0
    out = capsys.readouterr().out
    assert (
        "training" in out and "skipped: needs the 'rl' extra (stable_baselines3 is missing)" in out
    )


def test_debug_shows_a_missing_extra_as_the_import_error(monkeypatch):
    block(monkeypatch, "stable_baselines3")
    with pytest.raises(ModuleNotFoundError):
        main(["--debug", "train", "--scenario", "empty", "--no-curriculum", "--timesteps", "8"])


def test_an_unknown_missing_module_is_a_bug(monkeypatch):
    exc = ModuleNotFoundError("No module named 'nonexistent_pkg'", name="nonexistent_pkg")
    assert cli.missing_extra(exc) is None
    assert cli.missing_extra(ModuleNotFoundError("x", name="stable_baselines3.common")) == "rl"


# --------------------------------------------------------------------- the parser
def test_command_of_and_lazy_parser():
    assert command_of(["--debug", "rollout", "--seed", "3"]) == "rollout"
    assert command_of(["--help"]) is None and command_of(["nope"]) is None
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert list(sub.choices) == [c.name for c in SUBCOMMANDS]
    full = build_parser("rollout").parse_args(["rollout", "--seed", "3"])
    assert full.seed == 3 and full.run.__module__ == "benchmarks.rollout"


def test_rollout_json_and_table(tmp_path, capsys):
    out = tmp_path / "ep.json"
    args = ["rollout", "--scenario", "experiment-box", "--episodes", "2", "--json", str(out)]
    assert main(args) == 0
    text = capsys.readouterr().out
    data = json.loads(out.read_text())
    eps = data["episodes"]
    assert [e["seed"] for e in eps] == [0, 1] and all(e["reached"] for e in eps)
    assert data["summary"]["n"] == 2 and data["summary"]["success_rate"] == 1.0
    worst = min(e["min_clearance"] for e in eps)
    assert data["summary"]["min_clearance_worst"] == worst
    assert f"min clearance {worst:.3f} m" in text and "success 100.0%" in text
    # The SPL reference path is computed when the JSON is written (the table has no SPL).
    assert all(0.0 < e["shortest_path"] <= e["path_length"] for e in eps)
    assert 0.0 < data["summary"]["spl"] <= 1.0


# ------------------------------------------------------------- dataclass options
@dataclass(frozen=True)
class _Demo:
    count: int = 3
    """How many."""
    name: str | None = None
    """A name."""
    path: Path | None = None
    """A file."""
    mode: Literal["a", "b"] = "a"
    """The mode."""
    level: Literal["x", "y"] | None = None
    """An optional choice."""
    flag: bool = False
    """A switch."""
    auto: bool | None = None
    """Auto, yes or no."""
    sizes: tuple[int, ...] = (1, 2)
    """Some sizes."""
    maybe: tuple[str, ...] = cli_field((), nargs="*")
    """Zero or more."""
    pairs: tuple[str, ...] = cli_field((), action="append", metavar="K=V")
    """Repeatable."""


def test_dataclass_options_every_supported_type():
    p = argparse.ArgumentParser()
    add_dataclass_arguments(p, _Demo)
    assert dataclass_from_args(_Demo, p.parse_args([])) == _Demo()
    args = p.parse_args(
        ["--count", "5", "--name", "n", "--path", "f.txt", "--mode", "b", "--level", "y"]
        + ["--flag", "--auto", "no", "--sizes", "4", "5", "--maybe", "--pairs", "a=1"]
        + ["--pairs", "b=2"]
    )
    assert dataclass_from_args(_Demo, args) == _Demo(
        5, "n", Path("f.txt"), "b", "y", True, False, (4, 5), (), ("a=1", "b=2")
    )
    help_text = p.format_help()
    assert "How many. (default: 3)" in help_text and "--no-flag" in help_text
    for bad in (["--mode", "c"], ["--count", "x"], ["--auto", "maybe"]):
        with pytest.raises(SystemExit):
            p.parse_args(bad)


def test_parse_key_values():
    assert parse_key_values(["a=1", "b=x", "c=[1, 2]", "d=a=b"], "--o") == {
        "a": 1,
        "b": "x",
        "c": [1, 2],
        "d": "a=b",
    }
    for bad in ("a", "=1"):
        with pytest.raises(UsageError, match=f"--o '{bad}': expected KEY=VALUE"):
            parse_key_values([bad], "--o")
