"""Ball catching with a 5-joint arm on MuJoCo (Klink et al.'s task, spalp's own robot model).

A ball is thrown from ``x = d`` toward the catching plane ``x = 0``; the arm, whose links move in
that plane, must intercept it with a disc net that faces the thrower (+x). The task (context) is
``c = (phi, r, d)``:

- ``p* = (0, -r cos(phi), 0.75 + r sin(phi))`` is the point (m) the ballistic throw passes through,
- ``d`` is the x distance (m) the ball starts from,
- the flight time to ``p*`` is ``T = 0.5 + 0.05 d`` (s) and the initial velocity (m/s) is
  ``v0 = (p* - p0) / T + (0, 0, g T / 2)``, with ``p0 = (d, y0, z0)``, ``y0 ~ U[-0.75, -0.65]`` and
  ``z0 ~ U[0.8, 1.8]`` drawn from the environment's seeded RNG (nuisance noise, not context).

Control (100 Hz): an action is 5 desired joint velocities (rad/s), each bounded by its joint's range
per second. At each of the 5 physics substeps of 2 ms the desired positions integrate the action and
the torques ``Kp (q_des - q) - Kd qdot`` (clipped to the motor limits) are applied; MuJoCo's
``intvelocity`` actuators do exactly this (see ``assets/ball_catching.xml``). Contacts are checked
after every substep; any contact of the ball ends the episode, a success if it touches the net.

Reward per control step: ``0.275 - 0.005 ||a||^2`` (``a`` the clipped action in rad/s), plus on the
catching step ``50 + 25 (n . v_hat)^5`` with ``v_hat`` the unit ball velocity and ``n`` the net's
true face normal oriented into the net (away from the thrower), so a head-on catch earns the full
75. Observation (21 numbers, clipped to +-10): desired positions (5), joint positions (5), ball
position (3), joint velocities (5), ball velocity (3); ``observe_task=True`` appends ``c``.

Episodes last at most 200 control steps (2 s): the registered ``spalp/BallCatching-v0`` gets a
``TimeLimit`` wrapper, and the environment also truncates itself after ``max_episode_steps`` so a
directly constructed instance is bounded too. In practice the ball lands (or is caught) long before.
"""

from __future__ import annotations

from importlib import resources
from typing import Any

import gymnasium
import mujoco
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike

from spalp.schema import check_int
from spalp.tasks import TaskSpace

__all__ = [
    "EASY_MEAN",
    "EASY_VAR",
    "GRAVITY",
    "REST_QPOS",
    "RETURN_RANGE",
    "TARGET_MEAN",
    "TARGET_VAR",
    "TASK_SPACE",
    "BallCatchingEnv",
    "ball_initial_velocity",
    "flight_time",
    "sample_easy_context",
    "sample_target_context",
    "target_point",
]

#: Context bounds: phi (rad), r (m), d (m).
TASK_SPACE = TaskSpace(
    low=[0.125 * np.pi, 0.6, 0.75], high=[0.5 * np.pi, 1.1, 4.0], names=("phi", "r", "d")
)
#: Target distribution mu(c): independent Gaussians with these means and VARIANCES, then clipped.
TARGET_MEAN = np.array([0.3375 * np.pi, 0.85, 2.375])
TARGET_VAR = np.array([0.2 * np.pi, 0.15, 1.0])
#: SPDL's easy initial distribution (close throws into the resting net), same convention.
EASY_MEAN = np.array([0.68, 0.9, 0.85])
EASY_VAR = np.array([1e-3, 1e-3, 0.1])
for _arr in (TARGET_MEAN, TARGET_VAR, EASY_MEAN, EASY_VAR):
    _arr.setflags(write=False)

GRAVITY = 9.81  # m/s^2, as in the model's <option gravity>
SHOULDER_HEIGHT = 0.75  # m: z of the catching plane's polar origin (and of the shoulder joint)
#: Ball start noise (m): y0 ~ U[BALL_Y0_RANGE], z0 ~ U[BALL_Z0_RANGE].
BALL_Y0_RANGE = (-0.75, -0.65)
BALL_Z0_RANGE = (0.8, 1.8)

#: Rest pose of the 5 driven joints (rad): shoulder pitch, elbow pitch, forearm roll, wrist pitch,
#: palm roll (the order of ``qpos[:5]`` in the model). It puts the net centre at (0, -0.70, 1.32),
#: facing +x, with the hand bent 0.5 rad down at the wrist (so the two roll axes are not parallel).
REST_QPOS = np.array([1.05304046, -0.67592115, 0.0, -0.5, 0.0])
REST_QPOS.setflags(write=False)
RESET_POS_NOISE = 0.05  # rad: q ~ rest + U[-0.05, 0.05]
RESET_VEL_NOISE = 0.05  # rad/s: qdot ~ 0.05 N(0, 1)

N_JOINTS = 5
N_SUBSTEPS = 5  # 5 x 2 ms physics steps per control step: 100 Hz control
OBS_CLIP = 10.0
ALIVE_REWARD = 0.275
ACTION_COST = 0.005
CATCH_BONUS = 50.0
CATCH_ALIGN_BONUS = 25.0

#: Bounds (lower, upper) on the undiscounted return, for the teacher's [0, 1] normalisation.
#: Lower (a true bound): the most costly action, 0.275 - 0.005 * 114.24 = -0.296 per step, held
#: until the ball lands, which takes at most 1.145 s = 115 steps over all contexts and start
#: noise: -34.1.
#: Upper (practical): a head-on catch (bonus 75) at step 72 or earlier gives at most 94.8; catches
#: happen near the flight time T <= 0.7 s (70 steps). A catch much later than T could exceed 95
#: (the theoretical maximum is 75 + 0.275 * 115 = 106.6), so teachers should clip.
RETURN_RANGE = (-35.0, 95.0)

_ASSET = "ball_catching.xml"


def _sample_clipped_gaussian(
    rng: np.random.Generator, mean: np.ndarray, var: np.ndarray, n: int | None
) -> np.ndarray:
    n = None if n is None else check_int("n", n, ge=0)
    shape = (TASK_SPACE.dim,) if n is None else (int(n), TASK_SPACE.dim)
    samples = mean + np.sqrt(var) * rng.standard_normal(shape)
    return np.clip(samples, TASK_SPACE.low, TASK_SPACE.high)


def sample_target_context(rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """Contexts from the target distribution mu(c), clipped to the bounds.

    Returns shape ``(3,)`` when ``n`` is None, else ``(n, 3)``; columns (phi [rad], r [m], d [m]).
    """
    return _sample_clipped_gaussian(rng, TARGET_MEAN, TARGET_VAR, n)


def sample_easy_context(rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """Contexts from SPDL's easy initial distribution, clipped to the bounds (shapes as above)."""
    return _sample_clipped_gaussian(rng, EASY_MEAN, EASY_VAR, n)


def target_point(task: ArrayLike) -> np.ndarray:
    """The point ``p* = (0, -r cos(phi), 0.75 + r sin(phi))`` (m) for contexts of shape (..., 3)."""
    c = np.asarray(task, dtype=np.float64)
    phi, r = c[..., 0], c[..., 1]
    return np.stack(
        [np.zeros_like(phi), -r * np.cos(phi), SHOULDER_HEIGHT + r * np.sin(phi)], axis=-1
    )


def flight_time(d: ArrayLike) -> np.ndarray | float:
    """Time (s) the throw from distance ``d`` (m) takes to reach ``p*``: ``T = 0.5 + 0.05 d``."""
    t = 0.5 + 0.05 * np.asarray(d, dtype=np.float64)
    return float(t) if t.ndim == 0 else t


def ball_initial_velocity(task: ArrayLike, p0: ArrayLike) -> np.ndarray:
    """Initial ball velocity (m/s, shape (3,)) of the drag-free throw from ``p0`` through ``p*``.

    ``v0 = (p* - p0) / T + (0, 0, g T / 2)`` with ``T = flight_time(d)``. MuJoCo's semi-implicit
    Euler step makes the simulated ball fall ``g dt t / 2`` (<= 7 mm at T = 0.7 s) short of the
    exact parabola; this is left uncorrected so the formula is the reference's.
    """
    c = np.asarray(task, dtype=np.float64)
    t = 0.5 + 0.05 * c[2]
    v0 = (target_point(c) - np.asarray(p0, dtype=np.float64)) / t
    v0[2] += 0.5 * GRAVITY * t
    return v0


class BallCatchingEnv(gymnasium.Env):
    """Catch a thrown ball with the net of a 5-joint arm (MuJoCo).

    Parameters
    ----------
    render_mode:
        None or ``"rgb_array"`` (needs an OpenGL backend, e.g. ``MUJOCO_GL=egl``).
    task:
        Initial context (phi, r, d); None samples a fresh one from mu(c) at every reset until a task
        is given by :meth:`set_task` or ``reset(options={"task": c})``.
    observe_task:
        Append the context to the observation (24 numbers instead of 21).
    ball_only:
        Disable every collision of the robot and its pedestal (the ball can then only touch the
        ground): for testing throws.
    max_episode_steps:
        The environment truncates itself after this many control steps (default 200, as the
        registered TimeLimit).
    width, height:
        Size (pixels) of rendered frames.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}  # noqa: RUF012 (gymnasium API)

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        task: ArrayLike | None = None,
        observe_task: bool = False,
        ball_only: bool = False,
        max_episode_steps: int = 200,
        width: int = 480,
        height: int = 480,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        max_episode_steps = check_int("max_episode_steps", max_episode_steps, ge=1)
        self.render_mode = render_mode
        self.observe_task = bool(observe_task)
        self.ball_only = bool(ball_only)
        self.max_episode_steps = int(max_episode_steps)
        self._width, self._height = int(width), int(height)

        xml = resources.files("spalp.envs").joinpath("assets", _ASSET).read_text()
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._net_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "net")
        self._ball_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "ball")
        self._target_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "target")
        if self.ball_only:
            # Nothing but the ball has contype 1, so removing conaffinity of the robot geoms removes
            # every possible ball-robot contact; the ground stays.
            ground = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "ground")
            for g in range(m.ngeom):
                if g not in (ground, self._ball_id):
                    m.geom_conaffinity[g] = 0
        # Action bound: one joint range per second per joint (the model's ctrlrange says the same).
        joint_span = m.jnt_range[:N_JOINTS, 1] - m.jnt_range[:N_JOINTS, 0]
        self._a_max = joint_span.copy()
        self.action_space = spaces.Box(
            low=-joint_span.astype(np.float32), high=joint_span.astype(np.float32), dtype=np.float32
        )
        n_obs = 21 + (3 if self.observe_task else 0)
        self.observation_space = spaces.Box(
            low=-OBS_CLIP, high=OBS_CLIP, shape=(n_obs,), dtype=np.float32
        )
        self._task: np.ndarray | None = None if task is None else TASK_SPACE.check(task)
        self._episode_task = np.array(TARGET_MEAN)
        self._steps = 0
        self._done = True  # no episode before the first reset
        self._renderer: Any = None
        self._camera: Any = None

    # ------------------------------------------------------------------ tasks
    @property
    def task_space(self) -> TaskSpace:
        """The context bounds, :data:`TASK_SPACE`."""
        return TASK_SPACE

    @property
    def task(self) -> np.ndarray | None:
        """The task used at the next reset (None: sampled from mu(c)); a copy."""
        return None if self._task is None else self._task.copy()

    def set_task(self, task: ArrayLike | None) -> None:
        """Use ``task`` = (phi [rad], r [m], d [m]) from the next reset on (None: sample mu(c)).

        Raises ``ValueError`` if the task has the wrong shape, is not finite or is out of bounds.
        """
        self._task = None if task is None else TASK_SPACE.check(task)

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``options={"task": c}`` sets the task (as :meth:`set_task`) first."""
        super().reset(seed=seed)
        if options is not None and "task" in options:
            self.set_task(options["task"])
        rng = self.np_random
        task = sample_target_context(rng) if self._task is None else self._task.copy()
        self._episode_task = task

        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        q = REST_QPOS + rng.uniform(-RESET_POS_NOISE, RESET_POS_NOISE, N_JOINTS)
        d.qpos[:N_JOINTS] = q
        d.qvel[:N_JOINTS] = RESET_VEL_NOISE * rng.standard_normal(N_JOINTS)
        d.act[:] = q  # "hold position": the PD set-point starts at the (noisy) initial pose
        p0 = np.array(
            [task[2], rng.uniform(*BALL_Y0_RANGE), rng.uniform(*BALL_Z0_RANGE)], dtype=np.float64
        )
        d.qpos[N_JOINTS:] = p0
        m.site_pos[self._target_site] = target_point(task)  # visual only
        d.qvel[N_JOINTS:] = ball_initial_velocity(task, p0)
        # Position- and velocity-dependent quantities (contacts included) of the initial state;
        # step() keeps this invariant by ending each substep with mj_step1.
        mujoco.mj_forward(m, d)
        self._steps = 0
        self._done = False
        return self._obs(), {"task": task.copy(), "is_success": False, "ball_start": p0}

    def step(self, action: ArrayLike) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._done:
            raise RuntimeError("step() called before reset() or on a finished episode; reset first")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (N_JOINTS,) or not np.all(np.isfinite(a)):
            raise ValueError(
                f"action must be {N_JOINTS} finite desired joint velocities (rad/s), got {action!r}"
            )
        a = np.minimum(np.maximum(a, -self._a_max), self._a_max)
        m, d = self.model, self.data
        d.ctrl[:] = a
        ncon = 0
        for _ in range(N_SUBSTEPS):
            # mj_step2 integrates the state whose positions/velocities mj_step1 (or mj_forward at
            # reset) prepared; the following mj_step1 runs collision detection on the new state, so
            # contacts are known after every substep and the step stops at the first one.
            mujoco.mj_step2(m, d)
            mujoco.mj_step1(m, d)
            ncon = d.ncon
            if ncon:
                break
        self._steps += 1
        reward = ALIVE_REWARD - ACTION_COST * float(a @ a)
        terminated = ncon > 0
        success = False
        contact = None
        if terminated:
            # Every contact involves the ball (see the model), so the other geom says what it hit.
            others = set()
            for i in range(ncon):
                g1, g2 = int(d.contact.geom1[i]), int(d.contact.geom2[i])
                others.add(g2 if g1 == self._ball_id else g1)
            success = self._net_id in others
            if success:
                contact = "net"
                reward += self._catch_bonus()
            else:
                contact = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, min(others))
        truncated = not terminated and self._steps >= self.max_episode_steps
        self._done = terminated or truncated
        info = {"task": self._episode_task.copy(), "is_success": success, "contact": contact}
        return self._obs(), reward, terminated, truncated, info

    def _catch_bonus(self) -> float:
        """``50 + 25 (n . v_hat)^5`` with n the net's face normal pointing into the net."""
        xmat = self.data.geom_xmat[self._net_id].reshape(3, 3)
        # The cylinder's own z axis (a COLUMN of its world rotation matrix) is the outward normal
        # of the catching face (+x at rest); the ball flies against it into the net.
        n_in = -xmat[:, 2]
        v = self.data.qvel[N_JOINTS:]
        speed = float(np.linalg.norm(v))
        align = float(n_in @ v) / speed if speed > 0 else 0.0
        return CATCH_BONUS + CATCH_ALIGN_BONUS * align**5

    def _obs(self) -> np.ndarray:
        d = self.data
        parts = [d.act, d.qpos, d.qvel]
        if self.observe_task:
            parts.append(self._episode_task)
        obs = np.concatenate(parts)
        np.clip(obs, -OBS_CLIP, OBS_CLIP, out=obs)
        return obs.astype(np.float32)

    # ------------------------------------------------------------------ helpers
    def net_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World position (m, shape (3,)) of the net centre and its outward face normal (unit)."""
        xmat = self.data.geom_xmat[self._net_id].reshape(3, 3)
        return self.data.geom_xpos[self._net_id].copy(), xmat[:, 2].copy()

    def ball_position(self) -> np.ndarray:
        """World position (m, shape (3,)) of the ball centre."""
        return self.data.qpos[N_JOINTS:].copy()

    def ball_velocity(self) -> np.ndarray:
        """World velocity (m/s, shape (3,)) of the ball."""
        return self.data.qvel[N_JOINTS:].copy()

    @property
    def sim_time(self) -> float:
        """Simulated time (s) since the throw."""
        return float(self.data.time)

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        """An RGB frame, uint8 array of shape (height, width, 3), in ``rgb_array`` mode."""
        if self.render_mode is None:
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, height=self._height, width=self._width)
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            # Looking at the catching plane from the thrower's side, slightly from above.
            cam.lookat[:] = (0.5, -0.5, 1.1)
            cam.distance = 2.6
            cam.azimuth = 215.0
            cam.elevation = -10.0
            self._camera = cam
        self._renderer.update_scene(self.data, camera=self._camera)
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
