"""Where the env's physics runs: MJX's JAX implementation, its Warp implementation (MuJoCo Warp
behind the same ``mjx`` API) or MuJoCo's own C library on the CPU's threads (``native``,
``egohtr_rl/envs/native.py``), and the one place that reads contacts and constraint forces.

The two implementations lay out their internals differently (JAX: ``data._impl.contact`` and
``efc_force`` with one slot per candidate contact; Warp: ``contact__*`` arrays shared by every world
of a batch), so the env never reads them itself. It asks a ``ContactReader`` for the two things its
rewards and observations need:

- ``foot_loads_n``: the summed normal force on each foot (the contact reward, the critic's loads);
- ``touching``: per penalised robot body, whether it is in contact with the terrain (the
  undesired-contact penalty).

``InternalsReader`` reads MJX's JAX internals (the code the project has trained with). ``SensorReader``
reads MuJoCo sensors that ``add_contact_sensors`` puts in the model: a touch sensor per foot (every
contact of the foot body whose force ray crosses a box around its sole) and a contact sensor per
penalised geom (its number of active contacts). Both implementations compute those sensors, so the
Warp and native implementations read them; ``tests/envs/test_physics.py`` checks that the two readers
agree on recorded states.

Warp sizes its contact and constraint buffers up front (MJX passes them to ``make_data``):
``naconmax`` counts contacts over every world of a batch, ``njmax`` constraint rows per world.
"""

from __future__ import annotations

import dataclasses
import functools
import sys
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from egohtr_rl.envs import jmath
from egohtr_rl.envs import rewards as R
from egohtr_rl.envs.native import Actuation, NativeSim, usable_cores
from egohtr_rl.errors import InputError
from egohtr_rl.robot import g1

IMPLEMENTATIONS = ("jax", "warp", "native")
AUTO = "auto"  # resolved by ``resolve_physics`` before anything is built
WARP_MISSING_NOTE = (
    "note: env.physics = 'auto' runs MJX's JAX implementation on this GPU: warp-lang is not installed "
    "(pip install -e .[gpu] gives MJX-Warp, about 10x faster)"
)
# MuJoCo Warp's ``OverflowType`` bits that are solver caps, not dropped buffers: the solver or its line
# search stopped at ``opt.iterations`` / ``opt.ls_iterations``, which the task sets on purpose (as
# mjlab's tracking task does). Every other bit means contacts or constraint rows were dropped.
# (mujoco_warp/_src/types.py: ITERATIONS = 1 << 9, LS_ITERATIONS = 1 << 10; tests/envs/test_physics.py
# checks these against the installed MuJoCo Warp.)
WARP_SOLVER_CAP_BITS = (1 << 9) | (1 << 10)
TOUCH_SITE = "{side}_sole_box"  # one per foot, on its ankle-roll body
TOUCH_SENSOR = "{side}_sole_touch"
CONTACT_SENSOR = "contact_{geom}"
SOLE_BOX_MARGIN_M = 0.03  # the touch box reaches this far beyond the foot's collision geoms


class PhysicsError(InputError):
    """A physics setting that cannot run here: ``field`` is the env config's field (a task file's
    loader names the file; elsewhere the CLI prints it as any input error, exit 2)."""

    def __init__(self, field: str, message: str):
        super().__init__(None, field, message)
        self.message = message


def cuda_device_present() -> bool:
    """Whether JAX's default backend is a CUDA GPU."""
    return jax.default_backend() == "gpu"


def warp_installed() -> bool:
    try:
        import warp  # noqa: F401  # lazy: only to see whether the Warp implementation can run
    except ImportError:
        return False
    return True


def resolve_physics(config, has_cuda=cuda_device_present, has_warp=warp_installed):
    """``config`` with ``physics = "auto"`` replaced by the implementation that runs here: MJX-Warp on a
    CUDA GPU when warp-lang imports (MJX-JAX for the hardware variant, which Warp does not run, or when
    warp-lang is missing, with a note on stderr saying how to install it), and MuJoCo's C library
    without a GPU. Any other setting is returned as it is."""
    if config.physics != AUTO:
        return config
    if not has_cuda():
        impl = "native"
    elif config.hardware.enabled:
        impl = "jax"
    elif has_warp():
        impl = "warp"
    else:
        _note_warp_missing()
        impl = "jax"
    return dataclasses.replace(config, physics=impl)


def runnable_here(config, source: str | None, has_warp=warp_installed):
    """A recorded ``config`` (a run trained elsewhere) with physics this machine runs: MJX-Warp without
    warp-lang becomes what ``"auto"`` picks here (threads: this machine's cores), with a note on stderr
    naming ``source`` (none without it), so that a GPU run is evaluated, exported or viewed on a laptop."""
    if config.physics != "warp" or has_warp():
        return config
    here = resolve_physics(dataclasses.replace(config, physics=AUTO, native_threads=usable_cores()))
    if source is None:
        return here
    print(
        f"note: {source} trained on MJX-Warp; warp-lang is not installed here, so this runs {here.physics!r} "
        "physics (pip install -e .[gpu] for Warp)",
        file=sys.stderr,
        flush=True,
    )
    return here


@functools.cache
def _note_warp_missing() -> None:
    """The note, once per process (every config check resolves the setting again)."""
    print(WARP_MISSING_NOTE, file=sys.stderr, flush=True)


def check_physics(config) -> None:
    """A ``PhysicsError`` for an ``EnvConfig`` setting the chosen implementation cannot run
    (``physics = "auto"`` is checked as what it resolves to)."""
    config = resolve_physics(config)
    Physics(config.physics)  # a known implementation
    if config.physics == "warp" and config.hardware.enabled:
        raise PhysicsError(
            "env.physics",
            "'warp' does not run the hardware variant (per-env friction and gains); use physics = 'jax' there",
        )
    for name in ("warp_contacts_per_env", "warp_constraint_rows_per_env"):
        if getattr(config, name) < 0:
            raise PhysicsError(
                f"env.{name}", f"expected 0 (sized from the task) or a positive count, got {getattr(config, name)}"
            )
        if getattr(config, name) and config.physics != "warp":
            raise PhysicsError(
                f"env.{name}", f"sizes Warp's buffers; physics = {config.physics!r} cannot honour it (leave it 0)"
            )
    cores = usable_cores()
    if config.native_threads < 1:
        raise PhysicsError(
            "env.native_threads",
            f"expected a thread count >= 1, got {config.native_threads} "
            f"(default: the {cores} cores this process may use)",
        )
    if config.physics == "native" and config.native_threads > cores:
        print(
            f"warning: env.native_threads = {config.native_threads} is more than the {cores} cores this process may "
            "use; the extra threads only wait",
            file=sys.stderr,
        )


def add_contact_sensors(spec: mujoco.MjSpec, penalised_geoms: tuple[str, ...]) -> None:
    """A touch sensor per foot and a contact sensor per penalised geom (``SensorReader`` reads them).
    The touch box of a foot is the bounding box of its collision geoms plus ``SOLE_BOX_MARGIN_M``."""
    model = spec.compile()
    for side, foot, geom_names in zip(("left", "right"), g1.FOOT_BODIES, g1.FOOT_GEOMS):
        geoms = [model.geom(n).id for n in geom_names]
        lo = np.min([model.geom_pos[g] - model.geom_rbound[g] for g in geoms], axis=0) - SOLE_BOX_MARGIN_M
        hi = np.max([model.geom_pos[g] + model.geom_rbound[g] for g in geoms], axis=0) + SOLE_BOX_MARGIN_M
        site = spec.body(foot).add_site(
            name=TOUCH_SITE.format(side=side), type=mujoco.mjtGeom.mjGEOM_BOX, pos=(lo + hi) / 2, size=(hi - lo) / 2
        )
        site.group = 5  # hidden in viewers
        touch = spec.add_sensor(name=TOUCH_SENSOR.format(side=side), type=mujoco.mjtSensor.mjSENS_TOUCH)
        touch.objtype, touch.objname = mujoco.mjtObj.mjOBJ_SITE, site.name
    for geom in penalised_geoms:
        found = spec.add_sensor(name=CONTACT_SENSOR.format(geom=geom), type=mujoco.mjtSensor.mjSENS_CONTACT)
        found.objtype, found.objname = mujoco.mjtObj.mjOBJ_GEOM, geom
        found.intprm = [1, 1, 1]  # data "found" (bit 0), reduce "mindist", one slot


class InternalsReader:
    """Contacts from MJX's JAX implementation: one slot per candidate contact (``dist < 0`` is
    active), normal forces from the constraint forces of its pyramidal cone."""

    def __init__(self, model: mujoco.MjModel, geom_penalised_body: np.ndarray, num_penalised: int):
        self.foot_geoms = [jnp.array([model.geom(n).id for n in side]) for side in g1.FOOT_GEOMS]
        self.geom_penalised_body = jnp.asarray(geom_penalised_body)
        self.num_penalised = num_penalised

    def foot_loads_n(self, data) -> jax.Array:
        c = data._impl.contact
        force = data._impl.efc_force
        adr = c.efc_address
        # pyramidal cone with condim 3: the normal force is the sum of the 4 edge forces
        normal = sum(jnp.where(adr >= 0, force[jnp.clip(adr + i, 0, force.shape[0] - 1)], 0.0) for i in range(4))
        normal = jnp.where(c.dist < 0.0, normal, 0.0)
        out = []
        for geoms in self.foot_geoms:
            mine = jnp.isin(c.geom[:, 0], geoms) | jnp.isin(c.geom[:, 1], geoms)
            out.append(jnp.sum(jnp.where(mine, normal, 0.0)))
        return jnp.stack(out)

    def touching(self, data) -> jax.Array:
        c = data._impl.contact
        return R.touching_bodies(c.geom, c.dist, self.geom_penalised_body, self.num_penalised)


class SensorReader:
    """Contacts from the sensors ``add_contact_sensors`` put in the model (any implementation)."""

    def __init__(self, model: mujoco.MjModel, geom_penalised_body: np.ndarray, num_penalised: int):
        def adr(name: str) -> int:
            try:
                return int(model.sensor_adr[model.sensor(name).id])
            except KeyError:
                raise PhysicsError("env.physics", f"the model has no sensor {name!r} (add_contact_sensors)") from None

        self.touch_adr = jnp.array([adr(TOUCH_SENSOR.format(side=side)) for side in ("left", "right")])
        geoms = [g for g in range(model.ngeom) if geom_penalised_body[g] >= 0]
        self.found_adr = jnp.array([adr(CONTACT_SENSOR.format(geom=model.geom(g).name)) for g in geoms], jnp.int32)
        self.found_body = jnp.array([geom_penalised_body[g] for g in geoms], jnp.int32)
        self.num_penalised = num_penalised

    def foot_loads_n(self, data) -> jax.Array:
        return data.sensordata[self.touch_adr]

    def touching(self, data) -> jax.Array:
        found = data.sensordata[self.found_adr] > 0.5
        return jnp.zeros(self.num_penalised, bool).at[self.found_body].max(found)


@dataclass(frozen=True)
class Physics:
    """One implementation's way to build, reset and read the env's MJX model and data.

    ``contacts_per_env`` and ``constraint_rows_per_env`` size Warp's buffers (the JAX implementation
    sizes its own from the model); ``num_worlds`` is the largest batch that steps at once;
    ``threads`` step the native implementation's batch.
    """

    impl: str = "jax"
    contacts_per_env: int = 0  # 0: from the model's contact pairs (``contact_capacity``)
    constraint_rows_per_env: int = 0  # 0: 4 rows per contact (pyramidal cone, condim 3) + 2 per joint
    num_worlds: int = 1
    threads: int = 1

    def __post_init__(self):
        if self.impl not in IMPLEMENTATIONS:
            raise PhysicsError(
                "env.physics", f"expected {AUTO!r} or one of {', '.join(IMPLEMENTATIONS)}, got {self.impl!r}"
            )

    def put_model(self, model: mujoco.MjModel, actuation: Actuation | None = None):
        """The implementation's model: MJX's on the device, or (native) the C stepper of ``actuation``.
        Warp's prints a line per capped solve; those caps are counted as a metric instead."""
        if self.impl == "native":
            return NativeSim(model, actuation, self.threads)
        if self.impl == "jax":
            return mjx.put_model(model, impl="jax")
        check_warp()
        mx = mjx.put_model(model, impl="warp")
        opt = mx.opt._impl
        return mx.replace(
            opt=mx.opt.replace(_impl=opt.replace(warn_overflow=opt.warn_overflow & ~WARP_SOLVER_CAP_BITS))
        )

    def make_data(self, mx, model: mujoco.MjModel):
        if self.impl == "native":
            return mx.make_data()
        if self.impl == "jax":
            return mjx.make_data(mx)
        contacts = self.contacts_per_env or contact_capacity(model)
        rows = self.constraint_rows_per_env or 4 * contacts + 2 * model.njnt
        return mjx.make_data(model, impl="warp", naconmax=contacts * self.num_worlds, njmax=rows)

    def forward(self, mx, data):
        """Kinematics, velocities and sensors of ``data``'s state (``mj_forward``)."""
        return mx.forward(data) if self.impl == "native" else mjx.forward(mx, data)

    def clear_flags(self, data):
        """``data`` with Warp's overflow flags cleared (they stick until a reset): flags read after a
        step are that step's."""
        if self.impl != "warp":
            return data
        return data.replace(_impl=data._impl.replace(overflow=jnp.zeros_like(data._impl.overflow)))

    def overflowed(self, data) -> jax.Array:
        """Whether a step dropped contacts or constraint rows (Warp's buffers were too small)."""
        if self.impl != "warp":
            return jnp.zeros((), bool)
        return (data._impl.overflow & ~WARP_SOLVER_CAP_BITS) != 0

    def solver_capped(self, data) -> jax.Array:
        """Whether a step's constraint solver or line search stopped at its iteration cap (Warp reports it)."""
        if self.impl != "warp":
            return jnp.zeros((), bool)
        return (data._impl.overflow & WARP_SOLVER_CAP_BITS) != 0

    def reader(self, model: mujoco.MjModel, geom_penalised_body: np.ndarray, num_penalised: int):
        kind = InternalsReader if self.impl == "jax" else SensorReader
        return kind(model, geom_penalised_body, num_penalised)

    def restart(self, done: jax.Array, fresh, data):
        """``data`` with ``fresh``'s state fields (``STATE_FIELDS``) where ``done`` (a scalar of one
        env, or a leading batch axis): an episode that starts again. Every other field stays ``data``'s:
        the next step recomputes it from the state (what Warp reads first, ``WARP_STALE_READ``, is
        finite by ``revert_nonfinite``)."""
        return data.replace(**_where_fields(done, fresh, data, state_fields(data)))

    def revert_nonfinite(self, finite: jax.Array, data, previous):
        """``data`` where ``finite``, else ``data`` with ``previous``'s state fields and, on Warp, the
        fields its step reads before it rewrites them (``WARP_STALE_READ``): a blown-up step goes back
        to the state it started from, and nothing it left can reach the next step. Its other fields
        are garbage until that step recomputes them."""
        data = data.replace(**_where_fields(finite, data, previous, state_fields(data)))
        if self.impl != "warp":
            return data
        stale = _where_fields(finite, data._impl, previous._impl, WARP_STALE_READ)
        return data.replace(_impl=data._impl.replace(**stale))

    def take_state(self, pool, index: jax.Array, rest):
        """``rest`` with the state fields of a batched ``pool``'s entries ``index``."""
        return rest.replace(**{f: getattr(pool, f)[index] for f in state_fields(rest)})


def _where_fields(mask: jax.Array, new, old, fields: tuple[str, ...]) -> dict:
    """Each of ``fields``: ``new``'s where ``mask`` (broadcast over the trailing axes), else ``old``'s."""
    return {f: jmath.where_leading(mask, getattr(new, f), getattr(old, f)) for f in fields}


# What carries an env from one control step to the next: MuJoCo's full physics state, the user's inputs
# and the solver's warm start (mjSTATE_FULLPHYSICS | mjSTATE_USER | mjSTATE_WARMSTART, as mjx.Data names
# them). A step recomputes every other field (mj_forward) before it reads it, so the resets and the
# keep-the-last-finite-state rule copy these alone: on the demo one env's Warp data is ~137 KB and these
# ~2 KB (2026-12-23); the whole data, copied three times a step before, is ~1.1 GB at 8,192 envs.
# tests/envs/test_physics.py: a step from these fields over garbage equals the step from the data.
STATE_FIELDS = (
    "time",
    "qpos",
    "qvel",
    "act",
    "history",
    "qacc_warmstart",
    "plugin_state",
    "ctrl",
    "qfrc_applied",
    "xfrc_applied",
    "eq_active",
    "mocap_pos",
    "mocap_quat",
    "userdata",
)


# Fields of Warp's data (``_impl``) that its step reads before it rewrites them: entries of the sparse
# constraint Jacobian past the step's own rows, which enter multiplied by zero. Any finite values do
# (another state's give the same step), NaN does not (tests/envs/test_physics.py).
WARP_STALE_READ = ("efc__J", "efc__D")


def state_fields(data) -> tuple[str, ...]:
    """The ``STATE_FIELDS`` that ``data`` has (MJX's data has them all; the native stepper's a subset)."""
    return tuple(f for f in STATE_FIELDS if hasattr(data, f))


# MuJoCo's most contacts between a robot collider of this type and a terrain plane, box or convex hull
MAX_CONTACTS_PER_PAIR = {int(mujoco.mjtGeom.mjGEOM_SPHERE): 1, int(mujoco.mjtGeom.mjGEOM_CAPSULE): 2}
MAX_CONTACTS_OTHER = 8  # boxes and meshes (mjMAXCONPAIR)
CONTACT_MARGIN = 1.5  # Warp's buffers hold this many times the pairs' contacts


def contact_capacity(model: mujoco.MjModel) -> int:
    """Contacts one env's buffer holds: the explicit pairs' most contacts times ``CONTACT_MARGIN``."""
    total = 0
    for a, b in zip(model.pair_geom1, model.pair_geom2):
        robot = a if model.geom_bodyid[a] != 0 else b
        total += MAX_CONTACTS_PER_PAIR.get(int(model.geom_type[robot]), MAX_CONTACTS_OTHER)
    return max(1, int(np.ceil(CONTACT_MARGIN * total)))


def check_warp() -> None:
    """A ``PhysicsError`` saying how to install Warp when ``warp-lang`` is missing; Warp kept quiet."""
    try:
        import warp  # lazy: the optional Warp implementation only when asked for
    except ImportError:
        raise PhysicsError(
            "env.physics", "'warp' needs the warp-lang package: pip install -e .[gpu] (or set physics = 'jax')"
        ) from None
    warp.config.quiet = True  # no start-up banner or per-kernel load lines between the progress lines
