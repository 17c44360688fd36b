"""Hostile command lines (issue 11, items 4 and 5): argparse-style errors (exit 2) before any episode runs."""

from __future__ import annotations

import os

import pytest

from impedance_gym.cli import main

HAVE_PROC = os.path.isfile("/proc/version")
NEEDS_PROC = pytest.mark.skipif(not HAVE_PROC, reason="needs Linux /proc")


@pytest.fixture
def no_episodes(monkeypatch):
    """Every entry point that would run an episode fails the test if it is reached."""
    from impedance_gym.evaluation import demo, episodes, report, video

    def reached(*args, **kwargs):
        raise AssertionError("an episode started although the command should have been refused")

    monkeypatch.setattr(episodes, "evaluate", reached)
    monkeypatch.setattr(episodes, "run_episode", reached)
    monkeypatch.setattr(demo, "run_demo", reached)
    monkeypatch.setattr(video, "record_episode", reached)
    monkeypatch.setattr(report, "build_report", reached)


# {dir}: an existing folder, {file}: an existing file
CASES = [
    (["evaluate", "ButtonPress-v0", "--seed", "-1"], "--seed"),
    (["evaluate", "ButtonPress-v0", "--episodes", "99999999999999999999999"], "--episodes"),
    (["evaluate", "ButtonPress-v0", "--episodes", "0"], "--episodes"),
    (["evaluate", "ButtonPress-v0", "--episodes", "ten"], "--episodes"),
    (["evaluate", "ButtonPress-v0", "--out", "{dir}"], "is a directory"),
    (["evaluate", "ButtonPress-v0", "--out", ""], "--out must name a file"),
    (["evaluate", "ButtonPress-v0", "--out", "{file}/x.json"], "is not a directory"),
    (["demo", "--seed", "-1"], "--seed"),
    (["demo", "--out", "{file}"], "is not a directory"),
    (["demo", "--out", ""], "--out must name a folder"),
    (["render", "ButtonPress-v0", "--seed", "-1", "--out", "{dir}/v.mp4"], "--seed"),
    (["render", "ButtonPress-v0", "--out", "{dir}"], "is a directory"),
    (["render", "ButtonPress-v0", "--out", ""], "--out must name a file"),
    (["report", "--workers", "0", "--out", "{dir}/r"], "--workers"),
    (["report", "--workers", "100000", "--out", "{dir}/r"], "--workers"),
    (["report", "--episodes", "99999999999999999999999", "--out", "{dir}/r"], "--episodes"),
    (["report", "--out", "{file}"], "is not a directory"),
    (["report", "--out", ""], "--out must name a folder"),
]
# paths nobody can write, whoever runs the tests (root included)
PROC_CASES = [
    (["evaluate", "ButtonPress-v0", "--out", "/proc/version"], "cannot write '/proc/version'"),
    (["evaluate", "ButtonPress-v0", "--out", "/proc/no-such-dir/x.json"], "cannot write in '/proc'"),
    (["render", "ButtonPress-v0", "--out", "/proc/version.mp4"], "cannot write in '/proc'"),
    (["demo", "--out", "/proc/version"], "is not a directory"),
    (["report", "--out", "/proc/impedance-gym-report"], "cannot write in '/proc'"),
]


@pytest.mark.parametrize(
    ("argv", "needle"),
    [*CASES, *(pytest.param(*case, marks=NEEDS_PROC) for case in PROC_CASES)],
    ids=lambda v: " ".join(v) if isinstance(v, list) else None,
)
def test_bad_arguments_exit_2_before_any_episode(tmp_path, capsys, no_episodes, argv, needle):
    (tmp_path / "file.txt").write_text("a file")
    argv = [a.format(dir=tmp_path, file=tmp_path / "file.txt") for a in argv]
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--no-progress"] if argv[0] in ("evaluate", "report") else argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"impedance-gym {argv[0]}: error:" in err and needle in err, err
    assert "Traceback" not in err
    assert sorted(os.listdir(tmp_path)) == ["file.txt"]  # nothing written


def test_a_good_out_file_in_a_new_folder_is_still_written(tmp_path, capsys):
    out = tmp_path / "new" / "deeper" / "summary.json"
    assert main(["evaluate", "ButtonPress-v0", "--episodes", "1", "--json", "--no-progress", "--out", str(out)]) == 0
    assert out.is_file()
