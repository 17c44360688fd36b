"""impedance-gym sweep: grid and option parsing, seeds, workers, resume, atomic files, errors, Ray, outputs."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pandas as pd
import pytest

from impedance_gym.cli import build_parser, main
from impedance_gym.evaluation.episodes import InvalidConfigError
from impedance_gym.evaluation.sweep import (
    JOURNAL,
    RESULTS,
    SUMMARY,
    ParamSpec,
    SweepTask,
    atomic_write,
    episode_seed,
    expand_grid,
    parse_values,
    plan_sweep,
    run_sweep,
    run_sweep_episode,
    specs_from_tokens,
    value_range,
    wilson_interval,
)

ENV = "ButtonPress-v0"
STEPS = 15  # env steps per episode: enough for force/energy to move, fast enough for a test
PARAMS = [ParamSpec("stiffness", (100.0, 400.0), log=True), ParamSpec("ft_noise_std", (0, 0.05))]
POLICIES = ["moving-goal", "stationary-goal"]
# 2 x 2 points x 2 policies x 2 episodes = 16 rows
CLI_ARGS = ["sweep", ENV, "--param", "stiffness", "--range", "100", "400", "--num", "2", "--log",
            "--param", "ft_noise_std", "--values", "0,0.05", "--policies", ",".join(POLICIES), "--episodes", "2",
            "--seed", "7", "--max-steps", str(STEPS), "--no-progress"]  # fmt: skip
N_ROWS = 16


def sweep(out, workers=1, **kw):
    kw.setdefault("episodes", 2)
    return run_sweep(ENV, PARAMS, out, policies=POLICIES, seed=7, workers=workers, max_episode_steps=STEPS,
                     progress=False, **kw)  # fmt: skip


def tokens(argv):
    return build_parser().parse_args(["sweep", ENV, *argv]).sweep_tokens


# -- parsing and the grid ---------------------------------------------------------------------------------------
def test_parse_values_numbers_lists_words():
    assert parse_values("50,100,2e2") == [50, 100, 200.0]
    assert parse_values("0, 0.05") == [0, 0.05]
    assert parse_values("[0.01,0.01,0],(0,0,0)") == [[0.01, 0.01, 0], [0, 0, 0]]
    assert parse_values("goal_delta,goal_absolute") == ["goal_delta", "goal_absolute"]
    for bad in ("", "1,,2", "1x", "NaN", "Infinity", "[1,2"):
        with pytest.raises(InvalidConfigError):
            parse_values(bad)


def test_value_range_linear_and_log():
    assert value_range(0, 1, 3) == [0.0, 0.5, 1.0]
    logs = value_range(50, 1600, 6, log=True)
    assert logs[0] == 50.0 and logs[-1] == 1600.0 and len(logs) == 6
    assert [round(b / a, 9) for a, b in zip(logs[:-1], logs[1:], strict=True)] == [2.0] * 5  # geometric: x2 per step
    assert value_range(3, 3, 1) == [3.0]
    for args in ((0, 1, 0), (0, 10, 3, True), (1, 1, 2)):
        with pytest.raises(InvalidConfigError):
            value_range(*args)


def test_cli_tokens_repeated_param_grid():
    specs = specs_from_tokens(tokens(["--param", "stiffness", "--range", "50", "1600", "--num", "6", "--log",
                                      "--param", "ft_noise_std", "--values", "0,0.05"]))  # fmt: skip
    assert [s.name for s in specs] == ["stiffness", "ft_noise_std"]
    assert specs[0].log and not specs[1].log
    assert specs[0].values == tuple(value_range(50, 1600, 6, log=True)) and specs[1].values == (0, 0.05)
    grid = expand_grid(specs)
    assert len(grid) == 12 and grid[0] == {"stiffness": 50.0, "ft_noise_std": 0}  # first parameter slowest
    assert grid[1] == {"stiffness": 50.0, "ft_noise_std": 0.05} and grid[-1]["stiffness"] == 1600.0
    (lin,) = specs_from_tokens(tokens(["--param", "damping", "--num", "3", "--range", "0", "1"]))  # order-free
    assert lin.values == (0.0, 0.5, 1.0)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [([], "at least one --param"), (["--values", "1,2"], "must follow the --param"),
     (["--param", "stiffness"], "needs --values"), (["--param", "stiffness", "--range", "1", "2"], "needs --num"),
     (["--param", "stiffness", "--values", "1", "--range", "1", "2", "--num", "2"], "not both"),
     (["--param", "stiffness", "--num", "2"], "needs --range"),
     (["--param", "stiffness", "--values", "1,1"], "repeated"),
     (["--param", "stiffness", "--values", "0,1", "--log"], "positive"),
     (["--param", "stiffness", "--values", "1", "--param", "stiffness", "--values", "2"], "swept twice"),
     (["--param", "seed", "--values", "1"], "clashes")],
)  # fmt: skip
def test_bad_param_groups(argv, needle):
    with pytest.raises(InvalidConfigError, match=needle):
        expand_grid(specs_from_tokens(tokens(argv)))


def test_seeds_hash_the_row_not_python_hash():
    s = episode_seed(0, ENV, "moving-goal", {"stiffness": 200, "ft_noise_std": 0.0}, 3)
    # fixed value: sha256-based, independent of PYTHONHASHSEED, of key order and of 200 vs 200.0
    assert s == episode_seed(0, ENV, "moving-goal", {"ft_noise_std": 0, "stiffness": 200.0}, 3) == 18413119
    others = {episode_seed(0, ENV, "moving-goal", {"stiffness": 200}, i) for i in range(50)}
    assert len(others) == 50 and all(0 <= x < 2**32 for x in others)
    assert s != episode_seed(1, ENV, "moving-goal", {"stiffness": 200, "ft_noise_std": 0.0}, 3)
    tasks = plan_sweep(ENV, PARAMS, POLICIES, episodes=2, seed=7)
    assert len(tasks) == N_ROWS and len({t.key for t in tasks}) == N_ROWS
    assert [t.seed for t in tasks] == [t.seed for t in plan_sweep(ENV, PARAMS, POLICIES, episodes=2, seed=7)]


def test_wilson_interval():
    low, high = wilson_interval(8, 10)
    assert low == pytest.approx(0.4902, abs=1e-4) and high == pytest.approx(0.9433, abs=1e-4)
    assert wilson_interval(0, 5)[0] == 0.0 and wilson_interval(5, 5)[1] == 1.0


# -- invalid values fail before anything runs --------------------------------------------------------------------
@pytest.mark.parametrize(
    ("argv", "needle"),
    [(["--param", "stiffness", "--values=-1,200"], "stiffness must be"),
     (["--param", "stifness", "--values", "1,2"], "stifness"),
     (["--param", "ft_noise_std", "--values", "0,-0.1"], "ft_noise_std"),
     (["--param", "stiffness", "--values", "200", "--policies", "moving-goal,bogus"], "bogus"),
     (["--param", "stiffness", "--range", "1", "x", "--num", "2"], "--range needs a number"),
     (["--param", "stiffness", "--values", "200", "--episodes", "0"], "--episodes"),
     (["--param", "stiffness", "--values", "200", "--workers", "0"], "--workers")],
)  # fmt: skip
def test_invalid_param_exit_2(capsys, tmp_path, argv, needle):
    out = tmp_path / "never"
    with pytest.raises(SystemExit) as exc:
        main(["sweep", ENV, *argv, "--out", str(out), "--no-progress"])
    assert exc.value.code == 2
    captured = capsys.readouterr()
    assert needle in captured.err and "Traceback" not in captured.err and captured.out == ""
    assert not out.exists()  # nothing ran, nothing written


# -- running: workers, outputs, resume ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def baseline(tmp_path_factory):
    """The 16-row sweep with 1 worker (API)."""
    out = tmp_path_factory.mktemp("sweep1")
    result = sweep(out, workers=1)
    assert result.executed == N_ROWS and result.skipped == 0 and result.errors == 0
    return out, result


def test_two_workers_cli_same_table_and_outputs(baseline, tmp_path, capsys):
    out1, result1 = baseline
    out2 = tmp_path / "sweep2"
    assert main([*CLI_ARGS, "--workers", "2", "--out", str(out2)]) == 0
    text = capsys.readouterr().out
    assert "success rate [95% CI]" in text and "16 episodes (16 run now, 0 resumed" in text
    t1, t2 = pd.read_parquet(out1 / RESULTS), pd.read_parquet(out2 / RESULTS)
    pd.testing.assert_frame_equal(t1, t2)  # same seeds, same rows, whatever the worker count
    pd.testing.assert_frame_equal(pd.read_csv(out1 / SUMMARY), pd.read_csv(out2 / SUMMARY))

    assert len(t1) == N_ROWS and t1["error"].isna().all()
    for col in ("env_id", "policy", "stiffness", "ft_noise_std", "seed", "is_success", "time_to_success",
                "peak_force", "max_torque_ratio", "energy", "steps", "button_max_travel", "error"):  # fmt: skip
        assert col in t1.columns, col
    assert (t1["steps"] == STEPS).all() and (t1["energy"] > 0).all() and (t1["peak_force"] >= 0).all()
    assert sorted(t1["stiffness"].unique()) == [100.0, 400.0]
    assert t1["seed"].tolist() == [t.seed for t in plan_sweep(ENV, PARAMS, POLICIES, episodes=2, seed=7)]
    summary = pd.read_csv(out1 / SUMMARY)
    assert len(summary) == 8 and (summary["episodes"] == 2).all()
    assert {"success_rate", "ci_low", "ci_high", "mean_peak_force", "max_peak_force", "max_torque_ratio"} <= set(
        summary.columns)  # fmt: skip
    for name in ("stiffness", "ft_noise_std"):
        png = out2 / f"success_vs_{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not [p for p in os.listdir(out2) if ".tmp-" in p]  # no temporary files left


def test_resume_after_kill_runs_only_missing_rows(baseline, tmp_path):
    out1, result1 = baseline
    out = tmp_path / "resume"
    shutil.copytree(out1, out)
    (out / RESULTS).unlink()
    lines = (out / JOURNAL).read_text().splitlines(keepends=True)
    assert len(lines) == N_ROWS
    # a kill: the last 3 rows never made it, the 4th-last was torn mid-write
    (out / JOURNAL).write_text("".join(lines[:-4]) + lines[-4][: len(lines[-4]) // 2])
    result = sweep(out, workers=2)
    assert result.executed == 4 and result.skipped == N_ROWS - 4
    pd.testing.assert_frame_equal(result.results, result1.results)
    pd.testing.assert_frame_equal(pd.read_parquet(out / RESULTS), pd.read_parquet(out1 / RESULTS))
    again = sweep(out, workers=2, plot=False)  # everything is done: nothing runs
    assert again.executed == 0 and again.skipped == N_ROWS


def test_resume_a_smaller_sweep(baseline, tmp_path):
    """An interrupted sweep is a subset of its rows: episodes=1 first, then the full command runs the rest."""
    out1, result1 = baseline
    out = tmp_path / "partial"
    first = sweep(out, workers=2, episodes=1, plot=False)
    assert first.executed == N_ROWS // 2
    full = sweep(out, workers=2)
    assert full.executed == N_ROWS // 2 and full.skipped == N_ROWS // 2
    pd.testing.assert_frame_equal(full.results, result1.results)


# -- atomic output ------------------------------------------------------------------------------------------------
def test_atomic_write_never_leaves_a_truncated_file(tmp_path):
    target = tmp_path / "results.parquet"
    pd.DataFrame({"a": [1, 2]}).to_parquet(target)
    before = target.read_bytes()

    def dies_half_way(path):
        path.write_bytes(before[:10])  # half a file, then the writer dies
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        atomic_write(target, dies_half_way)
    assert target.read_bytes() == before  # the old file is intact
    assert os.listdir(tmp_path) == ["results.parquet"]  # and the temporary file is gone
    atomic_write(target, lambda p: pd.DataFrame({"a": [3]}).to_parquet(p))
    assert pd.read_parquet(target)["a"].tolist() == [3]


def test_a_second_sweep_on_a_busy_folder_is_refused(tmp_path):
    from impedance_gym.evaluation.sweep import _lock_dir

    tmp_path.mkdir(exist_ok=True)
    held = _lock_dir(tmp_path)  # a running sweep holds the folder
    try:
        with pytest.raises(InvalidConfigError, match="another sweep is running"):
            sweep(tmp_path, workers=1, validate=False)
    finally:
        held.close()
    assert not (tmp_path / JOURNAL).exists()


# -- failures in episodes -----------------------------------------------------------------------------------------
def flaky_episode(task: SweepTask) -> dict:
    """Raises on one row (stiffness 400, no noise, stationary goal, episode 1); else the normal episode."""
    if task.params["stiffness"] == 400.0 and task.params["ft_noise_std"] == 0 and task.policy == "stationary-goal" \
            and task.episode == 1:  # fmt: skip
        raise RuntimeError("injected failure")
    return run_sweep_episode(task)


def crashing_episode(task: SweepTask) -> dict:
    """Kills its worker process on one row; the other rows are cheap fakes (no physics)."""
    if task.params["stiffness"] == 100.0 and task.policy == "moving-goal" and task.episode == 0 \
            and task.params["ft_noise_std"] == 0.05:  # fmt: skip
        os._exit(3)
    return {"key": task.key, "env_id": task.env_id, "policy": task.policy, **task.params, "episode": task.episode,
            "seed": task.seed, "is_success": True, "steps": 1, "peak_force": 0.0, "max_torque_ratio": 0.0,
            "energy": 0.0, "error": None}  # fmt: skip


def test_episode_that_raises_records_error_and_sweep_goes_on(baseline, tmp_path):
    out1, result1 = baseline
    result = sweep(tmp_path / "flaky", workers=2, episode_fn=flaky_episode, plot=False)
    table = result.results
    bad = table["error"].notna()
    assert bad.sum() == 1 and result.errors == 1
    assert table.loc[bad, "error"].item() == "RuntimeError: injected failure"
    assert table.loc[bad, "peak_force"].isna().all()
    good = result1.results[~bad.to_numpy()].reset_index(drop=True)
    pd.testing.assert_frame_equal(table[~bad].reset_index(drop=True)[good.columns], good)
    row = result.summary.query("stiffness == 400 and ft_noise_std == 0 and policy == 'stationary-goal'")
    assert row["episodes"].item() == 1 and row["errors"].item() == 1
    assert sweep(tmp_path / "flaky", workers=2, plot=False).executed == 0  # an error row is a finished row ...
    retried = sweep(tmp_path / "flaky", workers=2, plot=False, retry_errors=True)  # ... unless asked to retry
    assert retried.executed == 1 and retried.errors == 0
    pd.testing.assert_frame_equal(retried.results, result1.results)
    # an episode env that raises (a real one, not injected) also gives an error row instead of an exception
    task = plan_sweep(ENV, [ParamSpec("stiffness", (200.0,))], ["moving-goal"], 1)[0]
    broken = SweepTask(task.env_id, task.policy, {"stiffness": "soft"}, 0, 1, "k")
    assert run_sweep_episode(broken)["error"].startswith("InvalidConfigError")


def test_worker_process_crash_records_error(tmp_path):
    result = sweep(tmp_path / "crash", workers=2, episode_fn=crashing_episode, plot=False, validate=False)
    table = result.results
    assert len(table) == N_ROWS and result.errors == 1
    (err,) = table["error"].dropna().tolist()
    assert "worker process died" in err
    assert table["is_success"].sum() == N_ROWS - 1


# -- Ray ------------------------------------------------------------------------------------------------------------
def test_ray_backend_gives_the_same_rows(baseline, tmp_path):
    pytest.importorskip("ray", reason="ray is not installed (pip install 'impedance-gym[ray]')")
    out1, result1 = baseline
    result = sweep(tmp_path / "ray", workers=2, backend="ray", plot=False)
    assert result.executed == N_ROWS
    pd.testing.assert_frame_equal(result.results, result1.results)


def test_ray_backend_without_ray_is_a_clear_error(monkeypatch, tmp_path, capsys):
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(SystemExit) as exc:
        main([*CLI_ARGS, "--backend", "ray", "--out", str(tmp_path / "x")])
    assert exc.value.code == 2 and "impedance-gym[ray]" in capsys.readouterr().err


def test_journal_rows_are_json_lines(baseline):
    out1, _ = baseline
    rows = [json.loads(line) for line in (out1 / JOURNAL).read_text().splitlines()]
    assert len(rows) == N_ROWS and all("key" in r and "seed" in r for r in rows)


def test_sweep_package_reexports_what_other_modules_import():
    """The sweep is a package split by idea; its __init__ keeps every name the CLI, report, plots and benchmarks use."""
    import impedance_gym.evaluation.sweep as sweep_pkg

    for name in ("ParamSpec", "SweepTask", "run_sweep", "run_sweep_episode", "specs_from_tokens", "format_summary",
                 "wilson_interval", "_column_value", "_lock_dir", "Journal", "atomic_write", "plan_sweep",
                 "build_results", "summarize_sweep", "write_outputs", "validate_sweep", "episode_seed"):  # fmt: skip
        assert hasattr(sweep_pkg, name), name
    assert set(sweep_pkg.__all__) <= set(dir(sweep_pkg))
    for module in ("grid", "episode", "journal", "executors", "tables", "driver"):
        assert getattr(sweep_pkg, module).__name__ == f"impedance_gym.evaluation.sweep.{module}"


# -- hostile input: every argument and output checked before the first episode (issue 11, items 4, 5) ----------
def fake_row(task: SweepTask) -> dict:
    """A finished row without physics (the shape run_sweep_episode gives)."""
    return {"key": task.key, "env_id": task.env_id, "policy": task.policy, **task.params, "episode": task.episode,
            "seed": task.seed, "is_success": True, "steps": 1, "peak_force": 0.0, "max_torque_ratio": 0.0,
            "energy": 0.0, "error": None}  # fmt: skip


def never_runs(task: SweepTask) -> dict:
    raise AssertionError("an episode ran although the sweep should have been refused")


@pytest.mark.parametrize(
    ("argv", "needle"),
    [(["--param", "stiffness", "--values", "200,[100,800]"], "mixes numbers and words or lists"),
     (["--param", "action_mode", "--values", "goal_delta,true"], "mixes"),
     (["--param", "stiffness", "--values", "200", "--seed", "-1"], "--seed"),
     (["--param", "stiffness", "--values", "200", "--episodes", "99999999999999999999999"], "--episodes"),
     (["--param", "stiffness", "--values", "200", "--episodes", "1000000000"], "--episodes"),
     (["--param", "stiffness", "--values", "200,400", "--episodes", "60000"], "at most 100,000"),
     (["--param", "stiffness", "--range", "1", "2", "--num", "1000000000"], "--num"),
     (["--param", "stiffness", "--values", "200", "--workers", "100000"], "--workers"),
     (["--param", "stiffness", "--values", "200", "--max-steps", "0"], "--max-steps"),
     (["--param", "stiffness", "--values", "200", "--ray-address", "auto"], "needs --backend ray")],
)  # fmt: skip
def test_bad_sweep_arguments_exit_2_before_any_episode(capsys, tmp_path, argv, needle):
    out = tmp_path / "never"
    with pytest.raises(SystemExit) as exc:
        main(["sweep", ENV, *argv, "--out", str(out), "--no-progress"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err and "impedance-gym sweep: error" in err
    assert not out.exists()


def test_plan_size_is_refused_before_it_is_built():
    with pytest.raises(InvalidConfigError, match="plans 400,000 episodes"):
        plan_sweep(ENV, PARAMS, POLICIES, episodes=50_000)  # 4 points x 2 policies x 50,000: nothing is allocated
    with pytest.raises(InvalidConfigError, match="at most 1,000"):
        ParamSpec("stiffness", tuple(range(1, 1002)))
    with pytest.raises(InvalidConfigError, match="seed"):
        plan_sweep(ENV, PARAMS, POLICIES, episodes=1, seed=-1)


@pytest.mark.parametrize("where", ["file", "empty", "proc", "results_is_a_dir", "journal_unwritable"])
def test_bad_output_folder_is_refused_before_any_episode(tmp_path, capsys, where):
    out = tmp_path / "out"
    if where == "file":
        out.write_text("a file, not a folder")
    elif where == "empty":
        out = ""
    elif where == "proc":
        if not os.path.isfile("/proc/version"):
            pytest.skip("needs Linux /proc")
        out = "/proc/version"
    elif where == "results_is_a_dir":  # the case that used to fail only after the last episode
        (out / RESULTS).mkdir(parents=True)
    else:
        if not os.path.isdir("/proc/self"):
            pytest.skip("needs Linux /proc")
        out.mkdir()
        (out / JOURNAL).symlink_to("/proc/version")
    with pytest.raises(InvalidConfigError, match="out_dir"):
        sweep(out, episode_fn=never_runs)
    with pytest.raises(SystemExit) as exc:
        main([*CLI_ARGS, "--out", str(out)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--out" in err and "Traceback" not in err


def test_mixed_kinds_that_pass_param_spec_still_fail_before_running(tmp_path):
    """The table check builds and serialises the tables of the plan before any episode (here: a list
    next to a word is fine as text; a dict parameter value is not)."""
    from impedance_gym.evaluation.sweep import check_table

    ok = [ParamSpec("stiffness", (200.0,)), ParamSpec("button_pos_range", ([0.0, 0.0, 0.0], "default"))]
    tasks = plan_sweep(ENV, ok, ["moving-goal"], 1)
    check_table([{"key": t.key, "env_id": ENV, "policy": t.policy, "stiffness": 200.0,
                  "button_pos_range": json.dumps(t.params["button_pos_range"]), "episode": 0, "seed": t.seed,
                  "error": "x"} for t in tasks], ["stiffness", "button_pos_range"])  # fmt: skip
    with pytest.raises(InvalidConfigError, match="one results table"):
        check_table([{"key": "a", "env_id": ENV, "policy": "moving-goal", "p": 1.0, "episode": 0, "seed": 0,
                      "error": "x"}, {"key": "b", "env_id": ENV, "policy": "moving-goal", "p": {"a": 1},
                                      "episode": 0, "seed": 0, "error": "x"}], ["p"])  # fmt: skip


def test_more_workers_than_cpus_warns(tmp_path, capsys, monkeypatch):
    from impedance_gym.evaluation import checks

    monkeypatch.setattr(checks, "_WARNED", set())
    cpus = checks.cpu_count()
    result = run_sweep(ENV, [ParamSpec("stiffness", (200.0,))], tmp_path, policies=["moving-goal"], episodes=1,
                       workers=cpus + 1, progress=False, plot=False, validate=False, episode_fn=fake_row)  # fmt: skip
    assert result.executed == 1
    assert f"{cpus + 1} workers on {cpus} CPUs" in capsys.readouterr().err


# -- journal trust (issue 11, item 9) --------------------------------------------------------------------------
def test_resume_key_covers_package_version_source_and_controller_backend(monkeypatch):
    import impedance_gym
    import impedance_gym.jit

    keys = {t.key for t in plan_sweep(ENV, PARAMS, POLICIES, episodes=1)}
    assert all(impedance_gym.__version__ in k for k in keys)
    monkeypatch.setattr(impedance_gym, "__version__", "99.0.0")
    assert not keys & {t.key for t in plan_sweep(ENV, PARAMS, POLICIES, episodes=1)}
    monkeypatch.undo()
    monkeypatch.setattr(impedance_gym.jit, "HAVE_NUMBA", not impedance_gym.jit.HAVE_NUMBA)  # the default backend
    assert not keys & {t.key for t in plan_sweep(ENV, PARAMS, POLICIES, episodes=1)}
    monkeypatch.undo()
    from impedance_gym.evaluation.sweep import grid

    monkeypatch.setattr(grid, "source_fingerprint", lambda: "edited-source")  # any change of the code or scenes
    assert not keys & {t.key for t in plan_sweep(ENV, PARAMS, POLICIES, episodes=1)}
    monkeypatch.undo()
    assert grid.source_fingerprint() in next(iter(keys))
    numpy_keys = {t.key for t in plan_sweep(ENV, PARAMS, POLICIES, 1, env_kwargs={"controller_backend": "numpy"})}
    assert '"controller_backend":"numpy"' in next(iter(numpy_keys))
    # the seeds do not change: the same command gives the same episodes whatever the code identity
    assert [t.seed for t in plan_sweep(ENV, PARAMS, POLICIES, 1)] == [t.seed for t in plan_sweep(
        ENV, PARAMS, POLICIES, 1, env_kwargs={"controller_backend": "numpy"})]  # fmt: skip


def test_a_journal_of_another_version_is_not_reused(baseline, tmp_path, capsys, monkeypatch):
    import impedance_gym

    out1, _ = baseline
    out = tmp_path / "upgraded"
    shutil.copytree(out1, out)
    monkeypatch.setattr(impedance_gym, "__version__", "99.0.0")
    result = sweep(out, episode_fn=fake_row, plot=False)
    assert result.executed == N_ROWS and result.skipped == 0  # nothing mixed in from 0.x rows
    assert f"{N_ROWS} row(s) belong to another sweep, package version" in capsys.readouterr().err


def test_tampered_journal_rows_are_rejected_and_run_again(baseline, tmp_path, capsys):
    out1, result1 = baseline
    out = tmp_path / "tampered"
    shutil.copytree(out1, out)
    lines = (out / JOURNAL).read_text().splitlines()
    edits = {2: ("peak_force", "abc"), 5: ("is_success", "yes"), 9: ("seed", 123), 12: ("stiffness", 5000.0),
             13: ("steps", 1.5)}  # fmt: skip
    for index, (column, value) in edits.items():
        row = json.loads(lines[index])
        row[column] = value  # the key stays valid: only the content is forged
        lines[index] = json.dumps(row)
    (out / JOURNAL).write_text("\n".join(lines) + "\n")
    result = sweep(out, workers=1, plot=False)
    assert result.executed == len(edits) and result.skipped == N_ROWS - len(edits)
    err = capsys.readouterr().err
    assert f"{len(edits)} row(s) are not trusted" in err
    assert "line 3: 'peak_force' is 'abc' (str), expected a number" in err
    assert "line 6: 'is_success' is 'yes' (str)" in err and "line 10: 'seed' is 123" in err
    pd.testing.assert_frame_equal(result.results, result1.results)  # the forged values never reach the table
    assert sweep(out, workers=1, plot=False).executed == 0  # the re-run rows (appended, last wins) are trusted


def test_check_row_accepts_real_and_error_rows(baseline):
    from impedance_gym.evaluation.sweep import Journal, check_row

    out1, _ = baseline
    rows = Journal(out1 / JOURNAL).read()
    tasks = plan_sweep(ENV, PARAMS, POLICIES, episodes=2, seed=7, max_episode_steps=STEPS)
    assert all(check_row(rows[t.key], t) is None for t in tasks)
    task = tasks[0]
    assert check_row({"key": task.key, "env_id": ENV, "policy": task.policy, **task.params, "episode": 0,
                      "seed": task.seed, "error": "RuntimeError: x"}, task) is None  # fmt: skip
    assert "expected text or null" in check_row({**rows[task.key], "error": 3}, task)
    assert "a number or a flag" in check_row({**rows[task.key], "button_travel": [1, 2]}, task)


def test_stale_plots_are_removed_from_a_reused_folder(baseline, tmp_path):
    out1, _ = baseline
    out = tmp_path / "reused"
    shutil.copytree(out1, out)
    (out / "success_vs_damping.png").write_bytes(b"\x89PNG from an older sweep over damping")
    result = sweep(out)
    assert result.executed == 0
    assert sorted(p.name for p in out.glob("success_vs_*.png")) == ["success_vs_ft_noise_std.png",
                                                                    "success_vs_stiffness.png"]  # fmt: skip
    sweep(out, plot=False)  # no figures this time: the old ones no longer match the tables
    assert not list(out.glob("success_vs_*.png"))


# -- no orphans, nothing exposed (issue 11, items 1-3) ---------------------------------------------------------
def sleepy_episode(task: SweepTask) -> dict:
    """Records this worker's pid in $IMPEDANCE_GYM_TEST_PIDS, then blocks (an episode that never ends)."""
    import time

    (Path(os.environ["IMPEDANCE_GYM_TEST_PIDS"]) / str(os.getpid())).touch()
    time.sleep(300)
    return fake_row(task)


def _alive(pid: int) -> bool:
    """The process exists and is not a zombie (an orphan's zombie waits for whoever adopted it)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


ORPHAN_DRIVER = """
import sys
sys.path.insert(0, sys.argv[1])
from test_sweep import ENV, PARAMS, POLICIES, sleepy_episode
from impedance_gym.evaluation.sweep import run_sweep
run_sweep(ENV, PARAMS, sys.argv[2], policies=POLICIES, episodes=1, workers=2, progress=False, plot=False,
          validate=False, episode_fn=sleepy_episode)
"""


@pytest.mark.slow
@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="reads process states from Linux /proc")
@pytest.mark.parametrize("sig", ["SIGTERM", "SIGKILL"])
def test_local_workers_exit_within_10_s_of_their_drivers_death(tmp_path, sig):
    import signal
    import subprocess
    import sys
    import time

    pids_dir = tmp_path / "pids"
    pids_dir.mkdir()
    env = {**os.environ, "IMPEDANCE_GYM_TEST_PIDS": str(pids_dir)}
    driver = subprocess.Popen([sys.executable, "-c", ORPHAN_DRIVER, os.path.dirname(__file__), str(tmp_path / "o")],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 240  # start-up of the driver and two spawned workers on a busy machine
        while len(workers) < 2 and time.monotonic() < deadline and driver.poll() is None:
            time.sleep(0.2)
            workers = [int(p.name) for p in pids_dir.iterdir()]
        assert len(workers) == 2, "the two workers never started their episodes"
        assert all(_alive(pid) for pid in workers)
        driver.send_signal(getattr(signal, sig))
        driver.wait(timeout=30)
        killed = time.monotonic()
        while any(_alive(pid) for pid in workers) and time.monotonic() - killed < 10:  # the bound
            time.sleep(0.1)
        left = [pid for pid in workers if _alive(pid)]
        assert not left, f"workers {left} outlived their driver (killed by {sig}) by 10 s"
        print(f"workers exited {time.monotonic() - killed:.1f} s after {sig} of their driver")
    finally:
        if driver.poll() is None:
            driver.kill()
        for pid in workers:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)


def _ray_process_tree(root: int) -> dict[int, str]:
    """pid -> command name of ``root`` and all its descendants (from /proc)."""
    parents, names = {}, {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    head, tail = fh.read().rsplit(")", 1)
            except OSError:
                continue
            parents[int(entry)] = int(tail.split()[1])
            names[int(entry)] = head.split("(", 1)[1]
    tree, grew = {root}, True
    while grew:
        children = {pid for pid, ppid in parents.items() if ppid in tree} - tree
        tree |= children
        grew = bool(children)
    return {pid: names.get(pid, "?") for pid in tree}


def listeners_episode(task: SweepTask) -> dict:
    """Runs ``ss -ltnp`` inside a Ray worker while the sweep's Ray instance is up and records every TCP
    listener of the driver's process tree (gcs_server, raylet, agents, workers) in $IMPEDANCE_GYM_TEST_SS."""
    import re
    import subprocess

    tree = _ray_process_tree(int(os.environ["IMPEDANCE_GYM_TEST_DRIVER"]))
    listing = subprocess.run(["ss", "-ltnpH"], capture_output=True, text=True, check=True).stdout
    found = []
    for line in listing.splitlines():
        pids = {int(p) for p in re.findall(r"pid=(\d+)", line)} & set(tree)
        if pids:
            found.append({"local": line.split()[3], "process": tree[min(pids)]})
    (Path(os.environ["IMPEDANCE_GYM_TEST_SS"]) / f"{task.seed}.json").write_text(json.dumps(found))
    return fake_row(task)


def _is_loopback(local: str) -> bool:
    host = local.rsplit(":", 1)[0].strip("[]")
    return host in ("127.0.0.1", "::1", "::ffff:127.0.0.1") or host.startswith("127.")


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("ss") is None, reason="needs ss (iproute2)")
def test_private_ray_instance_listens_on_loopback_only(tmp_path, monkeypatch, capsys):
    pytest.importorskip("ray", reason="ray is not installed (pip install 'impedance-gym[ray]')")
    ss_dir = tmp_path / "ss"
    ss_dir.mkdir()
    monkeypatch.setenv("IMPEDANCE_GYM_TEST_SS", str(ss_dir))  # Ray's workers inherit the driver's environment
    monkeypatch.setenv("IMPEDANCE_GYM_TEST_DRIVER", str(os.getpid()))
    # Ray's workers import this module to unpickle listeners_episode
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [os.path.dirname(__file__),
                                                                    os.environ.get("PYTHONPATH")])))  # fmt: skip
    result = run_sweep(ENV, [ParamSpec("stiffness", (200.0, 400.0))], tmp_path / "out", policies=["moving-goal"],
                       episodes=1, workers=2, backend="ray", progress=False, plot=False, validate=False,
                       episode_fn=listeners_episode)  # fmt: skip
    assert result.executed == 2 and result.errors == 0, result.results["error"].tolist()
    seen = [item for path in ss_dir.iterdir() for item in json.loads(path.read_text())]
    processes = {item["process"] for item in seen}
    assert {"gcs_server", "raylet"} <= processes, processes  # the check saw Ray's services, it is not vacuous
    exposed = sorted({f"{item['local']} ({item['process']})" for item in seen if not _is_loopback(item["local"])})
    assert not exposed, f"the private Ray instance listens beyond loopback: {exposed}"
    assert "listens beyond loopback" not in capsys.readouterr().err  # and the sweep's own check agrees
    print(f"{len({i['local'] for i in seen})} Ray listeners, all on loopback: {sorted({i['local'] for i in seen})}")


def _cli(*argv: str):
    import subprocess
    import sys
    import time

    start = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "impedance_gym.cli", *argv], capture_output=True, text=True,
                          timeout=60)  # fmt: skip
    return proc, time.monotonic() - start


@pytest.mark.slow
@pytest.mark.parametrize("server", ["refused", "silent-tcp", "grpc-not-ray", "not-an-address"])
def test_bad_ray_address_is_an_error_within_30_s(tmp_path, server):
    pytest.importorskip("ray", reason="ray is not installed (pip install 'impedance-gym[ray]')")
    import socket

    listener = grpc_server = None
    if server == "refused":
        address = "127.0.0.1:1"
    elif server == "silent-tcp":  # accepts connections, never answers
        listener = socket.create_server(("127.0.0.1", 0))
        address = f"127.0.0.1:{listener.getsockname()[1]}"
    elif server == "grpc-not-ray":  # speaks gRPC but is no Ray cluster: ray.init would retry for minutes
        from concurrent import futures

        import grpc  # a dependency of ray

        grpc_server = grpc.server(futures.ThreadPoolExecutor(max_workers=1))
        address = f"127.0.0.1:{grpc_server.add_insecure_port('127.0.0.1:0')}"
        grpc_server.start()
    else:
        address = "no-port-here:"
    try:
        proc, seconds = _cli("sweep", ENV, "--param", "stiffness", "--values", "200", "--episodes", "1",
                             "--backend", "ray", "--ray-address", address, "--out", str(tmp_path / "o"),
                             "--no-progress")  # fmt: skip
    finally:
        if listener is not None:
            listener.close()
        if grpc_server is not None:
            grpc_server.stop(0)
    last = proc.stderr.strip().splitlines()[-1]
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert last.startswith("impedance-gym sweep: error: --ray-address"), last
    assert seconds < 30, f"{seconds:.1f} s"  # the bound
    assert not (tmp_path / "o").exists()  # Ray is reached before the output folder is touched
    print(f"{server}: exit 2 after {seconds:.1f} s: {last}")


def test_private_ray_start_asks_for_loopback_and_names_any_exposed_port(monkeypatch, capsys):
    """Without starting Ray: the private instance is asked for 127.0.0.1 (with Ray's switch that keeps it
    loopback set while its processes start), and a listener found beyond loopback is named at start."""
    pytest.importorskip("ray", reason="ray is not installed (pip install 'impedance-gym[ray]')")
    from impedance_gym.evaluation import checks
    from impedance_gym.evaluation.sweep import executors

    seen = {}

    class FakeRay:
        def init(self, **kwargs):
            seen.update(kwargs, env=os.environ.get(executors._RAY_LOCAL_ONLY_ENV))

    monkeypatch.setattr(checks, "_WARNED", set())
    monkeypatch.setattr(executors, "exposed_listeners", lambda: ["0.0.0.0:6379 (gcs_server)"])
    monkeypatch.delenv(executors._RAY_LOCAL_ONLY_ENV, raising=False)
    executors._start_private(FakeRay(), 2)
    assert seen["_node_ip_address"] == "127.0.0.1" and seen["dashboard_host"] == "127.0.0.1"
    assert seen["include_dashboard"] is False and seen["num_cpus"] == 2 and seen["env"] == "0"
    assert executors._RAY_LOCAL_ONLY_ENV not in os.environ  # restored after the start
    err = capsys.readouterr().err
    assert "listens beyond loopback on 0.0.0.0:6379 (gcs_server)" in err and "firewall" in err
