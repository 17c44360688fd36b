"""Training-time teachers for the behaviour-cloning warm start (``warm_start.policy``), beside the package's scripts.

The warm start clones a memoryless network onto a teacher's actions, so every decision the teacher takes must be
one the network's observation can show. The thesis's moving-goal script (``moving-goal``) retracts from the button
when it *senses* the end of the travel -- a raise of lambda that the hand no longer follows, counted over 6 slow
steps -- which its observation does not hold: on the button at 100-1600 N/m, 42-63 % of the steps after the button
has latched (``OBS["pressed"]`` 1) are still labelled "press on" and the rest "retract", from the same kind of
observation (``baselines/README.md``, *Issue 9's targets*). ``moving-goal-latch`` is that script with one change: it
retracts on the first observation in which the latch reads 1 -- the latch the reward and success depend on, which
the observation holds to keep the MDP Markov -- so that its retract is a function of what the network sees.
``moving-goal-markov`` also raises lambda on every still step instead of after a count of them, so that its press
is one too; its clones press the stiff buttons that the script's clones stall on. ``moving-goal-observed`` reads
its phase from each observation too (it keeps no episode state), so that it can label the steps of episodes the
network drives (DAgger): the button's configs use it.

A teacher only labels demonstrations; every evaluation compares with the package's ``moving-goal`` on the plain env.
"""

from __future__ import annotations

import numpy as np

from impedance_gym.policies.button import ButtonObservation, MovingGoalPolicy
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


class MarkovMovingGoal(LatchRetractMovingGoal):
    """``moving-goal-latch`` with a press whose raises of lambda are a function of the observation too.

    The script raises lambda by ``lambda_step`` once the hand has been slower than ``slow_speed`` for
    ``settle_steps`` steps in a row (a count the network does not observe). Here the goal's lead along the axis
    past the hand's point on it -- lambda, which the observation holds as the goal's offset from the hand --
    grows by ``lambda_step / settle_steps`` on every step the hand is slower than ``slow_speed`` and is held
    otherwise (never below ``lambda_start``): the same mean rate of raises while the hand is still, with no
    count. The script's force limit and torque limit end the press (both checked on every press step, where the
    script checks the torque before a raise); the latch ends it as in ``moving-goal-latch``; approach and
    retract are the script's."""

    name = "moving-goal-markov"

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        if self.phase != 2 or obs[BUTTON_OBS["pressed"]] > 0.5:
            return super().act(obs, info)
        ob = ButtonObservation(obs)
        _, on_axis = self.on_axis(ob)
        _, lam = self.press_lead(ob, on_axis, info)
        if lam is None:
            self.phase = 3
            return super().act(obs, info)
        return self.action_towards(ob, on_axis + lam * ob.axis, self.rot)

    @staticmethod
    def on_axis(ob) -> tuple[float, np.ndarray]:
        """(s, x_ep): the hand's advance along the button axis from the cap top (m) and its point on the axis."""
        s = float((ob.hand_pos - ob.button_top) @ ob.axis)
        return s, ob.button_top + s * ob.axis

    def press_lead(self, ob, on_axis: np.ndarray, info: dict | None) -> tuple[float, float | None]:
        """(the observed lead of the goal past ``on_axis`` along the axis, the press's next lead): grown by
        ``lambda_step / settle_steps`` on a still step, held otherwise, never below ``lambda_start``; None at the
        force or torque limit."""
        lead = float((ob.goal_pos - on_axis) @ ob.axis)
        ratio = float(info.get("max_torque_ratio", 0.0)) if info else 0.0
        if float(ob.force @ ob.axis) > self.force_limit or ratio >= self.torque_ratio_limit:
            return lead, None
        slow = float(np.linalg.norm(ob.hand_vel)) < self.slow_speed
        return lead, max(self.lambda_start, lead + (self.lambda_step / self.settle_steps if slow else 0.0))


class ObservedPhaseMovingGoal(MarkovMovingGoal):
    """``moving-goal-markov`` whose phase, too, is read from each observation, so that it can label the steps of
    episodes another policy drives (DAgger, ``warm_start.dagger_rounds``).

    ``moving-goal-markov`` keeps two decisions as state: the approach ends once the hand has settled at the
    pre-press pose (2 cm above the cap) and never comes back, and a force or torque limit ends the press for the rest
    of the episode. On a network's own episodes (which do not settle where the script does, and may press harder)
    those states label 22-41 % of the unlatched steps "retract" (0.7-1.0 % on the teacher's own demonstrations;
    two DAgger rounds of ``markovpsd``, ``baselines/README.md``). Here, on every observation: latched -> retract to
    the pre-press pose; the hand at most ``engage_margin`` short of the pre-press depth along the button axis and
    within ``engage_radius`` of the axis -> press (the lead grown on still steps as in ``moving-goal-markov``, and
    lowered by ``lambda_step`` on a step at the force or torque limit instead of giving up); else approach the
    pre-press pose. ``phase`` is 1, 2 or 3 after every call, as the scripts'. Besides the observation it reads one
    thing, as the scripts do: the step's torque ratio in ``info`` (the torque limit), which DAgger's rollouts pass."""

    name = "moving-goal-observed"
    engage_margin = 0.002  # m short of the pre-press depth (the script's ``near`` for its settle)
    engage_radius = 0.004  # m off the button axis (the cap's radius is 5 mm)

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        ob = ButtonObservation(obs)
        rot = ob.pressing_rotation()
        pre_press = ob.button_top - self.approach_offset * ob.axis
        s, on_axis = self.on_axis(ob)
        off_axis = float(np.linalg.norm(ob.hand_pos - on_axis))
        if obs[BUTTON_OBS["pressed"]] > 0.5:
            self.phase = 3
        elif s >= -(self.approach_offset + self.engage_margin) and off_axis <= self.engage_radius:
            self.phase = 2
        else:
            self.phase = 1
        if self.phase != 2:
            return self.action_towards(ob, pre_press, rot)
        lead, lam = self.press_lead(ob, on_axis, info)
        if lam is None:  # at a limit: back off for this step; press again once below the limits
            lam = max(0.0, lead - self.lambda_step)
        return self.action_towards(ob, on_axis + lam * ob.axis, rot)


TEACHERS = {LatchRetractMovingGoal.name: LatchRetractMovingGoal, MarkovMovingGoal.name: MarkovMovingGoal,
            ObservedPhaseMovingGoal.name: ObservedPhaseMovingGoal}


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
