"""MuJoCo's own C physics behind the env: a batch of envs stepped on a persistent thread pool.

The env stays pure JAX. Its physics state is a small pytree, :class:`NativeData`, holding what
``mj_step`` reads (``qpos``, ``qvel``, ``ctrl``, the solver warmstart ``qacc_warmstart``, the applied
forces) and what the env's terms read after a step (``xpos``, ``xquat``, ``cvel``, ``subtree_com``,
``sensordata``). A control step of the whole batch is one ``jax.pure_callback`` (``vmap_method=
"broadcast_all"``: one host call for every env of a vmapped batch, not one per env) into
:class:`NativeSim`, whose threads each take the next env, load its state into their own ``MjData``,
run the control step's substeps and write the results back. The bindings release the GIL inside
``mj_step``, so the threads step in parallel.

Each env's warmstart travels with its state, so the solver starts where the env's last step ended
(as MJX's data does); a reset starts it at zero (as ``mjx.make_data``). The fields the env reads are
those ``MjData`` holds after ``mj_step``: kinematics, velocities and sensors of the last substep's
``mj_forward``, i.e. before that substep integrated (MJX's ``data`` after ``mjx.step`` holds the same).

An env whose state or accelerations blow up (MuJoCo's own checks in ``mj_step`` reset its data to the
model's defaults and warn) comes back non-finite, as from MJX, so the env ends its episode and counts it
in ``nonfinite``; MuJoCo's instability warnings go to no MUJOCO_LOG.TXT (:func:`mujoco_warning`).

The hardware variant: the PD gains are scaled per substep by :func:`egohtr_rl.envs.actuation.pd_command`
(the same function the MJX path uses), and the sliding friction drawn per episode is written into the
stepping thread's own copy of the model before each env's step (the model is otherwise shared).
"""

from __future__ import annotations

import copy
import itertools
import os
import threading
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import flax.struct
import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from egohtr_rl.envs.actuation import pd_command

# What mj_step reads, in the order of MuJoCo's state vector (mjtState bit order): one mj_setState and one
# mj_getState move them between the batch's arrays and a thread's MjData.
INPUT_FIELDS = ("qpos", "qvel", "qacc_warmstart", "ctrl", "qfrc_applied", "xfrc_applied")
STATE_SPEC = int(
    mujoco.mjtState.mjSTATE_QPOS
    | mujoco.mjtState.mjSTATE_QVEL
    | mujoco.mjtState.mjSTATE_WARMSTART
    | mujoco.mjtState.mjSTATE_CTRL
    | mujoco.mjtState.mjSTATE_QFRC_APPLIED
    | mujoco.mjtState.mjSTATE_XFRC_APPLIED
)
OUTPUT_FIELDS = ("xpos", "xquat", "cvel", "subtree_com", "sensordata")
# mj_step's checks of the state it starts from and of the accelerations it computes: on a bad value it
# resets the data to the model's defaults and warns
BAD_STATE = tuple(
    int(w)
    for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC)
)
UNSTABLE = "The simulation is unstable"


def mujoco_warning(message: str) -> None:
    """MuJoCo's warning handler while native physics steps (MuJoCo's own writes MUJOCO_LOG.TXT into the
    working directory): an unstable env is reported through its state (``NativeSim._work``) and counted by
    the env's ``nonfinite`` metric; any other warning becomes a Python ``RuntimeWarning``."""
    if UNSTABLE not in message:
        warnings.warn(f"MuJoCo: {message}", RuntimeWarning, stacklevel=2)


@flax.struct.dataclass
class NativeData:
    """One env's physics state for the C stepper (a leading batch axis when batched)."""

    qpos: jax.Array
    qvel: jax.Array
    ctrl: jax.Array
    qacc_warmstart: jax.Array
    qfrc_applied: jax.Array
    xfrc_applied: jax.Array
    xpos: jax.Array
    xquat: jax.Array
    cvel: jax.Array
    subtree_com: jax.Array
    sensordata: jax.Array


def get_data_into(data: mujoco.MjData, native: NativeData) -> None:
    """Write one env's ``native`` state (no batch axis) into MuJoCo's ``data``: its state, the solver
    warmstart and the poses, velocities and sensors the step left (as ``mjx.get_data_into`` does for MJX)."""
    for name in NativeData.__dataclass_fields__:
        getattr(data, name)[...] = np.asarray(getattr(native, name), np.float64).reshape(getattr(data, name).shape)


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity), the default of ``env.native_threads``."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def field_shapes(model: mujoco.MjModel) -> dict[str, tuple[int, ...]]:
    """The shape of each ``NativeData`` field for ``model`` (one env)."""
    return {
        "qpos": (model.nq,),
        "qvel": (model.nv,),
        "ctrl": (model.nu,),
        "qacc_warmstart": (model.nv,),
        "qfrc_applied": (model.nv,),
        "xfrc_applied": (model.nbody, 6),
        "xpos": (model.nbody, 3),
        "xquat": (model.nbody, 4),
        "cvel": (model.nbody, 6),
        "subtree_com": (model.nbody, 3),
        "sensordata": (model.nsensordata,),
    }


@dataclass(frozen=True)
class Actuation:
    """How a control step drives the joints: the model's position actuators at ``target`` (``gains``
    False), or with per-env Kp/Kd scales applied each substep and a per-env sliding friction."""

    substeps: int
    qadr: np.ndarray  # qpos address of each actuated joint, in actuator order
    vadr: np.ndarray  # dof address of each actuated joint
    kd: np.ndarray  # the model's joint damping gain per actuator (N m s / rad)
    gains: bool = False


class NativeSim:
    """A batch of ``model``'s envs stepped by MuJoCo's C library on ``threads`` threads."""

    def __init__(self, model: mujoco.MjModel, actuation: Actuation, threads: int):
        if threads < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        if model.na:
            raise ValueError(f"the native stepper carries no actuator activations; this model has {model.na}")
        self.model = model
        self.actuation = actuation
        self.threads = threads
        self.shapes = field_shapes(model)
        sizes = [int(np.prod(self.shapes[k])) for k in INPUT_FIELDS]
        if sum(sizes) != mujoco.mj_stateSize(model, STATE_SPEC):
            raise ValueError("MuJoCo's state layout is not the one INPUT_FIELDS assumes")
        self._split = np.cumsum(sizes)[:-1]
        # each thread steps with its own data and, when friction varies per env, its own model copy
        self._models = [copy.deepcopy(model) if actuation.gains else model for _ in range(threads)]
        self._datas = [mujoco.MjData(m) for m in self._models]
        self._pool = ThreadPoolExecutor(threads, thread_name_prefix="mujoco") if threads > 1 else None
        self._lock = threading.Lock()  # one batch at a time: the threads' MjData are scratch space
        mujoco.set_mju_user_warning(mujoco_warning)

    # ------------------------------------------------------------------ JAX side

    def make_data(self) -> NativeData:
        """A fresh state: the model's ``qpos0``, everything else zero (as ``mjx.make_data``)."""
        zeros = {k: jnp.zeros(s, jnp.float32) for k, s in self.shapes.items()}
        zeros["qpos"] = jnp.asarray(self.model.qpos0, jnp.float32)
        return NativeData(**zeros)

    def _result_shape(self, data: NativeData) -> NativeData:
        """Shapes of the result for ``data``'s leading axes (none inside ``vmap``; a batch outside it)."""
        lead = jnp.shape(data.qpos)[:-1]
        return NativeData(**{k: jax.ShapeDtypeStruct((*lead, *s), jnp.float32) for k, s in self.shapes.items()})

    def forward(self, data: NativeData) -> NativeData:
        """``mj_forward`` of ``data``'s state: its kinematics, velocities and sensors filled in."""
        args = [getattr(data, k) for k in INPUT_FIELDS]
        return jax.pure_callback(self._host_forward, self._result_shape(data), *args, vmap_method="broadcast_all")

    def step(
        self, data: NativeData, target: jax.Array, kp_scale: jax.Array, kd_scale: jax.Array, friction: jax.Array
    ) -> NativeData:
        """One control step (``actuation.substeps`` physics steps) towards the joint ``target``."""
        args = [getattr(data, k) for k in INPUT_FIELDS] + [target, kp_scale, kd_scale, friction]
        args = [jnp.asarray(a, jnp.float32) for a in args]
        return jax.pure_callback(self._host_step, self._result_shape(data), *args, vmap_method="broadcast_all")

    # ------------------------------------------------------------------ host side

    def _host_forward(self, *inputs):
        return self._run(inputs, None)

    def _host_step(self, *args):
        return self._run(args[: len(INPUT_FIELDS)], args[len(INPUT_FIELDS) :])

    def _run(self, inputs, control) -> NativeData:
        """Every env of the batch (any leading axes), forward only (``control`` None) or stepped."""
        lead = np.shape(inputs[0])[:-1]
        n = int(np.prod(lead, dtype=np.int64))
        src = np.concatenate([np.asarray(v, np.float64).reshape(n, -1) for v in inputs], axis=1)
        if control is not None:
            control = [np.asarray(c, np.float64).reshape(n, -1) for c in control]
        out = {k: np.empty((n, *self.shapes[k]), np.float64) for k in OUTPUT_FIELDS}
        out["state"] = np.empty_like(src)
        with self._lock:
            order = itertools.count()  # each thread takes the next env: uneven contact loads balance out
            if self._pool is None:
                self._work(0, order, n, src, control, out)
            else:
                jobs = [self._pool.submit(self._work, k, order, n, src, control, out) for k in range(self.threads)]
                for job in jobs:
                    job.result()
        fields = dict(zip(INPUT_FIELDS, np.split(out.pop("state"), self._split, axis=1))) | out
        return NativeData(**{k: v.reshape((*lead, *self.shapes[k])).astype(np.float32) for k, v in fields.items()})

    def _work(self, k: int, order, n: int, src: np.ndarray, control, out: dict) -> None:
        model, data = self._models[k], self._datas[k]
        act = self.actuation
        state = out["state"]
        results = [(out[name], name) for name in OUTPUT_FIELDS]
        for i in order:
            if i >= n:
                return
            mujoco.mj_setState(model, data, src[i], STATE_SPEC)
            warned = [data.warning[w].number for w in BAD_STATE]
            if control is None:
                mujoco.mj_forward(model, data)
            elif not act.gains:
                data.ctrl[:] = control[0][i]
                mujoco.mj_step(model, data, act.substeps)
            else:
                target, kp, kd, friction = control[0][i], control[1][i], control[2][i], control[3][i, 0]
                model.geom_friction[:, 0] = friction
                model.pair_friction[:, 0:2] = friction
                for _ in range(act.substeps):
                    ctrl, torque = pd_command(data.qpos[act.qadr], data.qvel[act.vadr], target, kp, kd, act.kd)
                    data.ctrl[:] = ctrl
                    data.qfrc_applied[:] = 0.0
                    data.qfrc_applied[act.vadr] = torque
                    mujoco.mj_step(model, data)
            mujoco.mj_getState(model, data, state[i], STATE_SPEC)
            for array, name in results:
                array[i] = getattr(data, name)
            if [data.warning[w].number for w in BAD_STATE] != warned:
                # the state or its accelerations blew up and MuJoCo reset this env's data to the model's
                # defaults (mj_checkPos/Vel/Acc): report it as MJX's step would, with a non-finite state,
                # so that the env ends the episode and counts it (``nonfinite``), not go on from the origin
                state[i] = np.nan
                for array, _ in results:
                    array[i] = np.nan

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False)
