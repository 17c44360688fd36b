"""A non-editable wheel ships the MJCF assets and works from any working directory."""

from __future__ import annotations

import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import gymnasium
import mujoco
import numpy
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out), str(ROOT)]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    if result.returncode != 0 and "hatchling" in result.stderr:
        pytest.skip("hatchling is not installed in this environment (pip install hatchling)")
    assert result.returncode == 0, result.stderr
    (path,) = out.glob("impedance_gym-*.whl")
    return path


def test_wheel_contains_the_assets(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    for asset in ("baxter_arm.xml", "button_press.xml", "knob_turn.xml", "door_open.xml"):
        assert f"impedance_gym/assets/{asset}" in names
    assert "impedance_gym/py.typed" in names  # PEP 561: type checkers use the package's annotations
    assert any(name.endswith(".dist-info/licenses/LICENSE") for name in names)
    assert not any(name.startswith("tests/") for name in names)


def test_installed_wheel_runs_from_another_directory(wheel, tmp_path):
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    python = env_dir / "bin" / "python"
    # reuse this environment's dependencies (mujoco, gymnasium, numpy) without its editable impedance_gym:
    # a path added by a .pth line is searched after the venv's own site-packages, and .pth files inside it
    # (the editable-install hook) are not run
    site = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    deps = {str(Path(m.__file__).resolve().parents[1]) for m in (numpy, mujoco, gymnasium)}
    Path(site, "deps.pth").write_text("\n".join(sorted(deps)) + "\n")
    install = subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps", str(wheel)],
                             capture_output=True, text=True, timeout=300)
    assert install.returncode == 0, install.stderr
    code = (
        "import impedance_gym, gymnasium as gym, pathlib; "
        "assert 'site-packages' in impedance_gym.__file__, impedance_gym.__file__; "
        "from impedance_gym.robot import assets_dir; assert 'site-packages' in str(assets_dir()); "
        "e = gym.make('ButtonPress-v0'); e.reset(seed=0); print('ok')"
    )
    work = tmp_path / "elsewhere"
    work.mkdir()
    run = subprocess.run([str(python), "-I", "-c", code], capture_output=True, text=True, cwd=work, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip().endswith("ok")


@pytest.mark.parametrize("args", [["--version"], ["version"]])
def test_version_flag_and_command(args):
    """``impedance-gym --version`` (argparse's flag, exit 0) and the ``version`` subcommand print the same line."""
    from impedance_gym import __version__

    proc = subprocess.run([sys.executable, "-m", "impedance_gym.cli", *args], capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"impedance-gym {__version__}"
