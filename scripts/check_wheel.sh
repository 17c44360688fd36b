#!/usr/bin/env bash
# Build the sdist and the wheel the way a user does (python -m build: the wheel is built from the sdist), check
# what they contain, install the wheel into a fresh virtual environment and run a whole episode from there, in
# another directory, through the installed copy only (python -I: no cwd, no PYTHONPATH on sys.path).
# The fresh venv borrows the dependencies (gymnasium, mujoco, numpy, ...) of the development venv through a
# .pth line instead of downloading them; .pth files inside that borrowed folder (the editable install's hook)
# are not run, so the package can only come from the wheel. Nothing is downloaded.
# Usage: bash scripts/check_wheel.sh [DIST_DIR]   (keeps the built files there; default: a temporary folder)
#        PYTHON=path/to/python overrides the development interpreter (default: .venv/bin/python).
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-.venv/bin/python}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
dist="${1:-$work/dist}"
mkdir -p "$dist"
now() { date +%s.%N; }

rm -f "$dist"/impedance_gym-*
"$PY" -m build --no-isolation --outdir "$dist" . >"$work/build.log" 2>&1 || { cat "$work/build.log"; exit 1; }
wheels=("$dist"/impedance_gym-*.whl)
sdists=("$dist"/impedance_gym-*.tar.gz)
[ "${#wheels[@]}" = 1 ] && [ -f "${wheels[0]}" ] && [ "${#sdists[@]}" = 1 ] && [ -f "${sdists[0]}" ] \
  || { echo "check_wheel: expected one wheel and one sdist in $dist" >&2; ls -l "$dist" >&2; exit 1; }
wheel="${wheels[0]}"
sdist="${sdists[0]}"

"$PY" - "$wheel" "$sdist" <<'PY'
import sys, tarfile, zipfile
wheel, sdist = sys.argv[1:]
names = set(zipfile.ZipFile(wheel).namelist())
need = ["impedance_gym/__init__.py", "impedance_gym/py.typed", "impedance_gym/assets/baxter_arm.xml",
        "impedance_gym/assets/button_press.xml", "impedance_gym/assets/knob_turn.xml",
        "impedance_gym/assets/door_open.xml"]
missing = [n for n in need if n not in names]
missing += [] if any(n.endswith(".dist-info/licenses/LICENSE") or n.endswith(".dist-info/LICENSE") for n in names) \
    else ["<dist-info>/LICENSE"]
assert not missing, f"the wheel lacks {missing}"
assert not any(n.startswith(("tests/", "baselines/", "reports/")) for n in names), "the wheel ships non-package files"
entry = [n for n in names if n.endswith("entry_points.txt")]
assert entry and "impedance-gym = impedance_gym.cli:main" in zipfile.ZipFile(wheel).read(entry[0]).decode()
with tarfile.open(sdist) as tar:
    members = {m.split("/", 1)[1] for m in tar.getnames() if "/" in m}
missing = [n for n in ("pyproject.toml", "README.md", "LICENSE", "CHANGELOG.md", "CITATION.cff", "SECURITY.md",
                       "impedance_gym/py.typed", "assets/baxter_arm.xml", "tests/conftest.py") if n not in members]
assert not missing, f"the sdist lacks {missing}"
PY

venv="$work/venv"
"$PY" -m venv "$venv"  # pip comes from the interpreter's bundled copy (ensurepip): no download
deps_site="$("$PY" -c 'import pathlib, mujoco; print(pathlib.Path(mujoco.__file__).resolve().parents[1])')"
new_site="$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
echo "$deps_site" >"$new_site/_check_wheel_deps.pth"

t0="$(now)"
"$venv/bin/python" -m pip install -q --no-deps --no-index "$wheel"
t1="$(now)"
mkdir "$work/elsewhere"
(cd "$work/elsewhere" && "$venv/bin/python" -I - "$venv" <<'PY'
import pathlib, sys
from importlib import resources
venv = pathlib.Path(sys.argv[1]).resolve()
import gymnasium as gym
import impedance_gym
from impedance_gym.policies import make_policy
from impedance_gym.robot import assets_dir

installed = pathlib.Path(impedance_gym.__file__).resolve()
assert venv in installed.parents, f"imported {installed}, not the wheel installed in {venv}"
assert venv in pathlib.Path(assets_dir()).resolve().parents, assets_dir()
assert resources.files("impedance_gym").joinpath("py.typed").is_file()
env = gym.make("ButtonPress-v0")
policy = make_policy("moving-goal", env)
obs, info = env.reset(seed=0)
steps = 0
while True:
    obs, reward, terminated, truncated, info = env.step(policy(obs, info))
    steps += 1
    if terminated or truncated:
        break
env.close()
assert info["is_success"], f"the moving-goal episode failed after {steps} steps: {info}"
print(f"episode: ButtonPress-v0 moving-goal seed 0 succeeded in {steps} steps")
PY
)
t2="$(now)"
version="$(cd "$work/elsewhere" && "$venv/bin/impedance-gym" --version)"
[ "$version" = "impedance-gym $("$PY" -c 'import impedance_gym; print(impedance_gym.__version__)')" ] \
  || { echo "check_wheel: the installed console script printed '$version'" >&2; exit 1; }
size() { du -k "$1" | cut -f1; }
secs() { "$PY" -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.1f}')" "$1" "$2"; }
echo "check_wheel: ok: $(basename "$wheel") ($(size "$wheel") KiB), $(basename "$sdist") ($(size "$sdist") KiB);" \
  "install $(secs "$t0" "$t1") s, import + episode $(secs "$t1" "$t2") s; console script: $version"
