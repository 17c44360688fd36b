"""Training-time teachers for the behaviour-cloning warm start (``warm_start.policy``), beside the package's scripts.

The warm start clones a memoryless network onto a teacher's actions, so every decision the teacher takes must be
one the network's observation can show. The thesis's moving-goal script (``moving-goal``) retracts from the button
when it *senses* the end of the travel -- a raise of lambda that the hand no longer follows, counted over 6 slow
steps -- which its observation does not hold: on the button at 100-1600 N/m, about half of the steps after the
button has latched (``OBS["pressed"]`` 1) are still labelled "press on" and the other half "retract", from the same
kind of observation (``baselines/README.md``, *Issue 9's targets*). ``moving-goal-latch`` is that script with one
change: it retracts on the first observation in which the latch reads 1 -- the latch the reward and success depend
on, which the observation holds to keep the MDP Markov -- so that its retract is a function of what the network sees.

A teacher only labels demonstrations; every evaluation compares with the package's ``moving-goal`` on the plain env.
"""

from __future__ import annotations

import numpy as np

from impedance_gym.policies.button import MovingGoalPolicy
from impedance_gym.tasks.button import BUTTON_OBS, ButtonPressTask


class LatchRetractMovingGoal(MovingGoalPolicy):
    """The moving-goal script, retracting (its phase 3) on the first observation of the button's latch."""

    name = "moving-goal-latch"

    def __init__(self, env) -> None:
        if not isinstance(getattr(env.unwrapped, "task", None), ButtonPressTask):
            raise ValueError("the moving-goal-latch teacher is for ButtonPress-v0 only (it reads the button's latch)")
        super().__init__(env)

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        if self.phase == 2 and obs[BUTTON_OBS["pressed"]] > 0.5:
            self.phase = 3
        return super().act(obs, info)


TEACHERS = {LatchRetractMovingGoal.name: LatchRetractMovingGoal}


def make_teacher(name: str, env):
    """The teacher ``name`` for ``env``: one of :data:`TEACHERS`, else the package's scripted policy of that name
    (``impedance_gym.policies.make_policy``); reset, ready for an episode. ValueError for an unknown name or a
    teacher of another task."""
    if name in TEACHERS:
        teacher = TEACHERS[name](env)
        teacher.reset()
        return teacher
    from impedance_gym.policies import make_policy

    try:
        return make_policy(name, env)
    except ValueError as err:
        raise ValueError(f"{err} (or a baselines teacher: {sorted(TEACHERS)})") from None
