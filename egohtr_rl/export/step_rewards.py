"""The env's reward terms scored on a plain-MuJoCo rollout, step by step: the same registered term
functions (``egohtr_rl/envs/terms.py``) on inputs gathered from ``mujoco.MjData``, so that the
viewer can plot what each term paid at each frame of a sim-to-sim episode."""

from __future__ import annotations

from dataclasses import dataclass

import jax
import mujoco
import numpy as np

from egohtr_rl.envs import rewards as R
from egohtr_rl.envs import terms as T
from egohtr_rl.envs.config import RewardConfig
from egohtr_rl.envs.contacts import penalised_contacts
from egohtr_rl.motion.types import RobotMotion
from egohtr_rl.robot import g1

PADDED_CONTACTS = 256  # contacts are padded to a fixed count so that one compiled scorer serves every step


@dataclass(frozen=True, eq=False)
class StepScorer:
    """What scoring a step needs besides the step's own data, for one policy on one task."""

    config: RewardConfig
    reference: dict[str, np.ndarray]  # the policy file's reference, (T, ...) per output
    ref_contact: np.ndarray  # (T, 2) the task's foot-contact labels
    body_ids: np.ndarray  # (K,) tracked bodies in the model, the policy's body order
    root_id: int
    qadr: np.ndarray  # (J,) the policy's joints in qpos
    soft_lower: np.ndarray  # (J,)
    soft_upper: np.ndarray
    body_weight_n: float
    geom_penalised_body: np.ndarray  # (ngeom,)
    reference_touch: np.ndarray  # (T, K')
    anchor: int
    feet: tuple[int, ...]
    hands: tuple[int, ...]

    @property
    def term_names(self) -> tuple[str, ...]:
        return tuple(t.name for t in T.active_rewards(self.config))


def step_scorer(
    model: mujoco.MjModel,
    reference: dict[str, np.ndarray],
    body_names: list[str],
    joint_names: list[str],
    motion: RobotMotion,
    config: RewardConfig,
) -> StepScorer:
    """The scorer of a policy whose file names ``body_names`` and ``joint_names``, on the task whose
    reference is ``motion`` (its contact labels and the bodies its poses rest on the terrain)."""
    if motion.num_frames != len(reference["body_pos_w"]):
        raise ValueError(f"the task's clip has {motion.num_frames} frames, the policy's {len(reference['body_pos_w'])}")
    lower, upper = g1.soft_joint_limits(model, tuple(joint_names))
    root = model.body(g1.ROOT_BODY).id
    pen = penalised_contacts(model, motion, g1.SUPPORT_GEOMS, config.undesired_contacts_ref_margin_m)
    return StepScorer(
        config=config,
        reference=reference,
        ref_contact=np.asarray(motion.contact, np.float32),
        body_ids=np.array([model.body(b).id for b in body_names]),
        root_id=root,
        qadr=g1.joint_qpos_indices(model, tuple(joint_names)),
        soft_lower=lower,
        soft_upper=upper,
        body_weight_n=float(model.body_subtreemass[root] * 9.81),
        geom_penalised_body=pen.geom_body,
        reference_touch=pen.reference_touch,
        anchor=body_names.index(g1.ANCHOR_BODY),
        feet=tuple(body_names.index(b) for b in g1.FOOT_BODIES),
        hands=tuple(body_names.index(b) for b in g1.HAND_BODIES),
    )


class StepRewards:
    """Scores the steps of one episode in order: ``__call__`` after each step returns every active
    term times its weight (per second of control, as the env sums them before its ``dt``)."""

    def __init__(self, scorer: StepScorer):
        self.s = scorer
        self.history = np.zeros((scorer.config.contact_window_steps, 2), np.float32)
        terms = T.active_rewards(scorer.config)
        weights = {t.name: float(getattr(scorer.config, t.name)) for t in terms}
        config = scorer.config
        self._score = jax.jit(lambda r: {t.name: weights[t.name] * t.fn(r, config) for t in terms})
        self._count = jax.jit(R.undesired_body_count)

    def __call__(
        self, data: mujoco.MjData, frame: int, action: np.ndarray, last_action: np.ndarray, foot_force_n: np.ndarray
    ) -> dict[str, float]:
        s, ref = self.s, self.s.reference
        loaded = (foot_force_n > s.config.contact_load_fraction * s.body_weight_n).astype(np.float32)
        self.history = np.concatenate([self.history[1:], loaded[None]], axis=0)
        states = tuple(
            np.asarray(a, np.float32)
            for a in T.tracked_body_states(data.xpos, data.xquat, data.cvel, data.subtree_com[s.root_id], s.body_ids)
        )
        ref_states = tuple(ref[f"body_{k}_w"][frame] for k in ("pos", "quat", "lin_vel", "ang_vel"))
        inputs = T.reward_inputs(
            body_states_w=states,
            ref_states_w=ref_states,
            ref_contact=s.ref_contact[frame],
            load_fraction=self.history.mean(axis=0),
            joint_pos=np.asarray(data.qpos[s.qadr], np.float32),
            joint_soft_limits=R.soft_limits_at(
                s.soft_lower, s.soft_upper, ref["joint_pos"][frame], s.config.joint_limit_covers_reference
            ),
            action=np.asarray(action, np.float32),
            last_action=np.asarray(last_action, np.float32),
            undesired_contacts=self._undesired(data, frame),
            anchor=s.anchor,
            feet=s.feet,
            hands=s.hands,
        )
        return {k: float(v) for k, v in self._score(inputs).items()}

    def _undesired(self, data: mujoco.MjData, frame: int) -> jax.Array:
        """The env's count (``rewards.undesired_body_count``) over this step's contacts, padded with
        inactive ones to a fixed count."""
        n = max(PADDED_CONTACTS, data.ncon)
        geom = np.zeros((n, 2), np.int32)
        dist = np.ones(n, np.float32)
        geom[: data.ncon] = data.contact.geom[: data.ncon]
        dist[: data.ncon] = data.contact.dist[: data.ncon]
        return self._count(geom, dist, self.s.geom_penalised_body, self.s.reference_touch[frame])
