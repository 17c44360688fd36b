"""Parameter sweeps: run scripted policies over a grid of env kwargs, in parallel, resumably.

impedance-gym sweep ButtonPress-v0 --param stiffness --range 50 1600 --num 6 --log \
    --param ft_noise_std --values 0,0.05 --policies moving-goal,stationary-goal --episodes 20 --out sweep_out

API: :func:`parse_values`, :func:`value_range`, :class:`ParamSpec`, :func:`expand_grid`, :func:`episode_seed`,
:func:`specs_from_tokens` (the CLI's ``--param`` groups), :func:`plan_sweep` (a list of :class:`SweepTask`),
:func:`validate_sweep`, :func:`run_sweep` (returns a :class:`SweepResult`), :func:`run_sweep_episode` (one row),
:func:`build_results`, :func:`summarize_sweep`, :func:`wilson_interval`, :func:`format_summary`,
:func:`write_outputs` (each file written only if its content changed), :class:`Journal`, :func:`atomic_write`,
:func:`write_if_changed`.

Every env kwarg the task validates can be swept (``stiffness``, ``damping``, ``ft_noise_std``, ``joint_noise_std``,
``friction``, ``door_pos_range``, ...): values are numbers, ``[x,y,z]`` lists or words, and every grid point is
built once (env made and closed) before any episode runs, so a bad value fails at once with the env's message.
Also checked before the first episode: one kind of value per parameter (numbers, true/false, or words and
lists: a column of the parquet table), the plan's size (at most ``checks.MAX_EPISODES`` planned episodes,
``checks.MAX_VALUES`` values per parameter, ``checks.MAX_WORKERS`` workers; more workers than CPUs warns), and
that ``out_dir`` and the journal and tables in it can be written (:func:`check_outputs`).
Ctrl-C stops the sweep at once (the episodes in flight are dropped, the journal keeps the rest); a folder is
locked (``.sweep.lock``) while a sweep writes it. Parallelism: ``--backend local`` is a ``spawn`` process pool
(``--workers``, default: the CPUs this process may use), one fresh env per episode; a worker process that dies
(segfault, OOM kill) is replaced, the episodes it may have held are re-run one by one and the one that kills its
worker again gets an error row. Each worker watches its driver and exits within about a second of the driver's
death, whatever killed it (SIGKILL and SIGTERM run no clean-up in the driver).

Outputs (in ``out_dir``)
------------------------
* ``journal.jsonl``: append-only, one JSON row per finished episode, flushed and fsynced as each episode
  finishes (written by the driving process only). A killed sweep loses at most the episodes in flight; a
  re-run of the same command skips every row already in the journal (rows are identified by a key over
  env id, policy, parameter point, episode index, base seed, fixed env kwargs, the step cap, the package
  version and the controller backend: rows of another version or backend are reported and not reused). A
  torn last line (a kill mid-write) is ignored; a row whose identity or column types are wrong
  (:func:`check_row`) is reported with its line number and its episode runs again.
* ``results.parquet``: one row per episode of the planned sweep, rebuilt from the journal at the end:
  ``env_id``, ``policy``, one column per swept parameter, ``episode``, ``seed``, ``is_success``,
  ``time_to_success`` (s, simulated; NaN if never), ``steps`` (episode length), ``peak_force`` (N),
  ``max_torque_ratio`` (max |tau_i|/limit_i before saturation), ``energy`` (J, below), ``torque_saturated``,
  ``unstable``, ``return``, ``env_stiffness``, the task's scalar ``info`` entries at the last step
  (ButtonPress-v0: ``button_travel``, ``button_max_travel`` (m), ``pressed``; KnobTurn-v0: ``knob_angle``,
  ``knob_max_angle`` (rad), ``knob_axis_moment`` (N m), ``grasped``; DoorOpen-v0: ``door_angle``,
  ``door_max_angle`` (rad), ``arc_deviation``, ``arc_deviation_max`` (m), ``hinge_torque`` (N m), ``target_angle``,
  ``grasped``),
  ``<key>_max`` (max |info[key]| over the env steps for the keys the task lists in ``Task.track_abs_max``,
  e.g. DoorOpen-v0's ``hinge_torque_max``, KnobTurn-v0's ``knob_axis_moment_max``), ``policy_phase`` (the
  scripted policy's ``phase`` at the end, -1 if it has none: where a failed script stopped) and ``error`` (None, or
  ``"ExceptionType: message"`` when the episode raised or its worker process died; the metrics are then NaN).
* ``summary.csv``: per parameter point x policy: ``episodes`` (without errors), ``successes``,
  ``success_rate`` with its 95 % Wilson interval (``ci_low``, ``ci_high``), ``mean_peak_force``,
  ``max_peak_force``, ``max_torque_ratio``, ``mean_energy``, ``mean_time_to_success``, ``errors``.
* ``success_vs_<param>.png`` for every swept parameter: success rate with its 95 % interval vs the
  parameter (one curve per policy, and per value of the other parameters when there are few), log x for a
  ``log`` parameter; a second panel with the mean peak force. Figures an earlier sweep left in ``out_dir``
  (other parameters, or ``--no-plot`` this time) are removed, so every figure matches the tables.

Every file is written to a temporary file in ``out_dir`` and moved into place with ``os.replace``: a reader
never sees a truncated file.

Energy
------
``energy`` is the absolute mechanical work of the seven arm joint motors over the episode,
``E = sum_k sum_i |tau_i,k * qd_i,k| * dt`` (J), with ``tau_k`` the joint torques applied at env step k
(``info["joint_torque"]``, as applied at the step's last physics step), ``qd_k`` the true joint velocities
at the end of that step and ``dt`` the env step (0.02 s). Positive and negative work both count (motors
do not recover energy), and no work is moved from one joint to another. Non-finite steps (unstable
physics) are skipped.

Seeds
-----
Episode seeds are ``sha256(json([seed, env_id, policy, sorted params, episode]))`` truncated to 32 bits,
so a row's seed depends only on the command line and the row, never on the worker count, the backend or the
order in which episodes finish: the same command gives the same table. Each episode runs in a fresh env.

Running a large sweep on a Ray cluster
--------------------------------------
Install the package with its Ray extra on every node (``pip install 'impedance-gym[ray,cli]'``, same
version everywhere), then start the cluster::

    # on the head node
    ray start --head --port=6379
    # on every other node (the address ray start --head printed)
    ray start --address=HEAD_IP:6379

and run the sweep from any node of the cluster (the head, usually)::

    impedance-gym sweep DoorOpen-v0 --param stiffness --range 2 20 --num 10 --log \
        --param friction --values 0,0.5,1 --episodes 100 --out door_sweep \
        --backend ray --ray-address auto

``--ray-address auto`` connects to the cluster this node belongs to (or pass ``HEAD_IP:6379``); a HOST:PORT
that does not answer gRPC within 5 s, or a connection not made within 15 s, is an error. Without
``--ray-address`` the sweep starts a private local Ray instance with ``--workers`` CPUs, every service bound to
127.0.0.1 (a listener elsewhere, should a Ray version open one, is named in a warning). With a cluster,
``--workers`` (default: the cluster's CPU count) bounds the episodes in flight; each episode takes one CPU.
The driver writes ``--out`` on its own disk; episodes give the same rows as with ``--backend local``. An
interrupted run (Ctrl-C, a lost driver) resumes from ``--out/journal.jsonl`` when the same command is run
again; ``ray stop`` on each node shuts the cluster down.

Layout
------
:mod:`.grid` (parameters, the grid, the plan and its seeds), :mod:`.episode` (one episode, run in a worker),
:mod:`.journal` (the journal, atomic writes, the folder lock), :mod:`.executors` (local process pool, Ray),
:mod:`.tables` (results, summary, the text table, output files) and :mod:`.driver` (:func:`run_sweep`);
every public name (and the few private helpers other modules use) is re-exported here.
"""

from __future__ import annotations

from impedance_gym.evaluation.sweep.driver import SweepResult, check_outputs, run_sweep
from impedance_gym.evaluation.sweep.episode import _column_value, run_sweep_episode
from impedance_gym.evaluation.sweep.grid import (
    BACKENDS,
    DEFAULT_POLICIES,
    LEADING_COLUMNS,
    METRIC_COLUMNS,
    RESERVED,
    ParamSpec,
    SweepTask,
    code_identity,
    episode_seed,
    expand_grid,
    parse_values,
    plan_sweep,
    specs_from_tokens,
    validate_sweep,
    value_range,
)
from impedance_gym.evaluation.sweep.journal import (
    JOURNAL,
    Journal,
    _lock_dir,
    atomic_write,
    check_row,
    write_if_changed,
)
from impedance_gym.evaluation.sweep.tables import (
    RESULTS,
    SUMMARY,
    Z_95,
    build_results,
    check_table,
    format_summary,
    summarize_sweep,
    wilson_interval,
    write_outputs,
)

__all__ = [
    "BACKENDS", "DEFAULT_POLICIES", "JOURNAL", "LEADING_COLUMNS", "METRIC_COLUMNS", "RESERVED", "RESULTS",
    "SUMMARY", "Z_95", "Journal", "ParamSpec", "SweepResult", "SweepTask", "atomic_write",
    "build_results", "check_outputs", "check_row", "check_table", "code_identity", "episode_seed", "expand_grid",
    "write_if_changed",
    "format_summary", "parse_values", "plan_sweep", "run_sweep", "run_sweep_episode", "specs_from_tokens",
    "summarize_sweep", "validate_sweep", "value_range", "wilson_interval", "write_outputs", "_column_value",
    "_lock_dir",
]  # fmt: skip
