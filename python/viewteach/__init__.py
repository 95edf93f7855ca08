"""viewteach: a virtual 5-DOF robot hand taught by keyboard, as Gymnasium environments with
pixel observations on CPU, and the engine's teaching, training and evaluation pipeline.

This package is a thin layer over the Rust library (the same functions the ``viewteach`` CLI
calls); the native half is ``viewteach._viewteach``. Errors from the engine arrive as
``ValueError`` with the CLI's message (a bad scene names ``file:line: key ...``).

Quick start::

    import numpy as np, viewteach
    envs = viewteach.VectorEnv("push", 64, seed=0)
    obs, info = envs.reset(seed=0)                      # obs: uint8 [64, 256, 256]
    for _ in range(100):
        obs, rew, term, trunc, info = envs.step(envs.action_space.sample())
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

from ._viewteach import (
    Demo,
    Model,
    _VecEnv,
    bundled_scene,
    check_scene,
    evaluate,
    merge,
    play,
    rl,
    scripted_demo,
    train,
)

__all__ = [
    "VectorEnv",
    "ViewteachEnv",
    "make",
    "Demo",
    "Model",
    "bundled_scene",
    "check_scene",
    "evaluate",
    "merge",
    "play",
    "rl",
    "scripted_demo",
    "train",
    "ENV_IDS",
]

#: Gymnasium ids registered on import, and their scene.
ENV_IDS = {"viewteach/Push-v0": "push", "viewteach/PickPlace-v0": "pick_place"}


def _starts_arg(starts: Any) -> list[float] | None:
    if starts is None:
        return None
    a = np.asarray(starts, dtype=np.float32)
    if a.ndim == 1 and a.shape[0] == 2:  # (x, y): not enough to know the yaw here
        raise ValueError("starts: give (x, y, yaw) rows")
    if a.shape[-1] != 3 or a.ndim not in (1, 2):
        raise ValueError(f"starts: expected shape (3,) or (num_envs, 3) of (x, y, yaw), got {a.shape}")
    return a.ravel().tolist()


class VectorEnv(gym.vector.VectorEnv):
    """``num_envs`` episodes of one scene stepped in lock-step by the engine.

    Follows ``gymnasium.vector.VectorEnv`` (1.x):

    - ``reset(seed=, options=)`` -> ``(obs, info)``; ``step(actions)`` ->
      ``(obs, reward, terminated, truncated, info)``.
    - Autoreset ``AutoresetMode.NEXT_STEP`` (Gymnasium's default, in ``metadata``): the step
      after an episode ended ignores that sub-environment's action and returns the first
      observation of its next episode, with reward 0 and both flags False.
    - Observations: the camera images, ``uint8 [num_envs, H, W]`` (256 x 256 in the bundled
      scenes); a fresh array each step (moved from Rust to numpy without a further copy).
      With ``model`` and ``observation="scores"`` the PCA factor scores of eq. (1),
      ``float32 [num_envs, N_PC]``, instead; ``"image+scores"``: a dict of both.
    - Actions: ``float32 [num_envs, A]`` in key presses of the scene's A active DOFs (push:
      x, y, theta; pick-and-place: x, z, alpha); 1.0 moves a DOF's PD target by one key press
      (the scene's ``hand.increment``); values beyond +-1 are clamped as the engine's actor is.
    - Reward: eq. (14), ``-alpha_I D_I(I, I_G) - alpha_H D_H(x, x_G)``, from the image and the
      hand's DOFs only. The goal (I_G, x_G) is that of ``model`` (a ``Model`` or model path),
      else the last frame of ``demo``, else (default) the last frame and hand position of the
      scripted demonstrator's run from the scene's own cube start: what ``viewteach demo`` then
      ``viewteach train`` would store. The paper's r_fail is not added at t_max.
    - ``terminated``: the view-based goal, r >= r_goal (or a physics fault: ``info["aborted"]``).
      ``truncated``: t_max actions without the goal.
    - ``info`` (arrays over sub-environments, each with its ``_key`` mask): ``cube_pose``
      [B, 7] (true position and quaternion x, y, z, w), ``success`` (true-state success),
      ``cube_distance``, ``hand_dof`` [B, 5], ``d_image``, ``d_hand``, ``t``, ``aborted``,
      ``start`` [B, 3]. The true state is never in the observation.
    - Starts: ``starts`` (``(x, y, yaw)`` or ``[num_envs, 3]``) fixes each sub-environment's
      cube start; ``None`` draws each episode's start uniformly from the scene's ``[demo]``
      region, from a stream seeded by (seed, sub-environment, episode): observations are bit
      identical for a seed whatever ``threads``. ``reset(options={"starts": ...})`` replaces
      the starts (``{"starts": None}`` returns to drawing them); ``options={"reset_mask": m}``
      resets only the sub-environments of the boolean array ``m``.
    - ``seed``: the start streams' seed (``None``: taken from the clock; ``reset(seed=)``
      restarts them). Nothing else in the environment is random.
    - ``threads``: the engine's worker threads for this environment (default: all cores), in a
      pool of its own; results do not depend on it. The GIL is released while the engine steps.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        scene: str,
        num_envs: int,
        *,
        starts: Any = None,
        seed: int | None = None,
        threads: int | None = None,
        model: Any = None,
        demo: Any = None,
        observation: str = "image",
    ):
        if int(num_envs) < 1:
            raise ValueError("num_envs must be at least 1")
        if observation not in ("image", "scores", "image+scores"):
            raise ValueError(f"observation: `{observation}` is not image, scores or image+scores")
        self.observation = observation
        self._env = _VecEnv(
            str(scene), int(num_envs), starts=_starts_arg(starts), seed=seed, threads=threads, model=model, demo=demo,
            scores=observation != "image",
        )
        spec = self._env.spec
        self.num_envs = int(num_envs)
        self.scene = str(scene)
        self.active_dofs: list[str] = list(spec["active"])
        self.increment = np.asarray(spec["increment"], dtype=np.float32)
        self.t_max: int = spec["t_max"]
        self.r_goal: float = spec["r_goal"]
        self.r_fail: float = spec["r_fail"]
        self.task: str = spec["task"]
        self.threads: int = spec["threads"]
        self.goal_image: np.ndarray = spec["goal_image"]
        self.hand_goal = np.asarray(spec["hand_goal"], dtype=np.float32)
        h, w = self._env.image_size
        a = len(self.active_dofs)
        image = gym.spaces.Box(0, 255, (h, w), np.uint8)
        scores = gym.spaces.Box(-np.inf, np.inf, (spec["n_pc"] or 0,), np.float32)
        self.single_observation_space = {
            "image": image, "scores": scores, "image+scores": gym.spaces.Dict({"image": image, "scores": scores})
        }[observation]
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (a,), np.float32)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (self.num_envs, a), np.float32)
        if seed is not None:
            self._np_random, self._np_random_seed = gym.utils.seeding.np_random(seed)
            self.action_space.seed(seed)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        kwargs: dict[str, Any] = {}
        if "starts" in options:
            s = options.pop("starts")
            if s is None:
                kwargs["region"] = True
            else:
                kwargs["starts"] = _starts_arg(s)
        if options:
            raise ValueError(f"reset: unknown options {sorted(options)} (known: starts, reset_mask)")
        if mask is not None:
            m = np.asarray(mask)
            if m.shape != (self.num_envs,) or m.dtype != np.bool_:
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},)")
            kwargs["mask"] = m.tolist()
        obs, scores, info = self._env.reset(seed=seed, **kwargs)
        return self._compose(obs, scores), info

    def _compose(self, obs, scores):
        if self.observation == "image":
            return obs
        if self.observation == "scores":
            return scores
        return {"image": obs, "scores": scores}

    def step(self, actions):
        a = np.asarray(actions, dtype=np.float32)
        if a.shape != self.action_space.shape:
            raise ValueError(
                f"actions have shape {a.shape}, expected (num_envs, active DOFs) = {self.action_space.shape}"
            )
        obs, scores, reward, terminated, truncated, info = self._env.step(np.ascontiguousarray(a))
        return self._compose(obs, scores), reward, terminated, truncated, info

    def close_extras(self, **kwargs):
        self._env = None


class ViewteachEnv(gym.Env):
    """One episode of a scene as a ``gymnasium.Env`` (``viewteach.make("push")``,
    ``gymnasium.make("viewteach/Push-v0")``): the spaces, reward, termination and info of
    :class:`VectorEnv` for a single sub-environment (info values are scalars and arrays of
    one episode). ``reset(options={"start": (x, y, yaw)})`` sets the cube start (``None``:
    drawn from the scene's ``[demo]`` region); ``render()`` returns the camera image as RGB.
    ``threads`` defaults to 1 (one episode has little to spread; run many of these, or one
    :class:`VectorEnv`, to use more cores).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, scene: str = "push", *, start: Any = None, threads: int | None = 1,
                 model: Any = None, demo: Any = None, render_mode: str | None = None):
        self._vec = VectorEnv(scene, 1, starts=start, threads=threads, model=model, demo=demo)
        self.observation_space = self._vec.single_observation_space
        self.action_space = self._vec.single_action_space
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, render_fps=int(round(1.0 / self._vec._env.spec["control_dt"])))
        self._obs: np.ndarray | None = None

    @property
    def vector_env(self) -> VectorEnv:
        """The underlying one-episode :class:`VectorEnv`."""
        return self._vec

    @staticmethod
    def _one(info: dict[str, Any]) -> dict[str, Any]:
        return {k: (v[0].item() if v[0].ndim == 0 else v[0]) for k, v in info.items() if not k.startswith("_")}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        opts: dict[str, Any] = {}
        if options and "start" in options:
            opts["starts"] = options["start"]
        if seed is None and not getattr(self, "_seeded", False):
            # An unseeded first reset draws its seed from the generator Gymnasium just made.
            seed = int(self.np_random.integers(2**63))
        self._seeded = True
        obs, info = self._vec.reset(seed=seed, options=opts)
        self._obs = obs[0]
        return obs[0], self._one(info)

    def step(self, action):
        a = np.asarray(action, dtype=np.float32)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action has shape {a.shape}, expected {self.action_space.shape}")
        obs, r, term, trunc, info = self._vec.step(a[None, :])
        self._obs = obs[0]
        return obs[0], float(r[0]), bool(term[0]), bool(trunc[0]), self._one(info)

    def render(self):
        if self._obs is None:
            return None
        return np.repeat(self._obs[:, :, None], 3, axis=2)


def make(scene: str = "push", **kwargs: Any) -> ViewteachEnv:
    """A single-episode environment of a bundled scene name (``push``, ``pick_place``) or a
    scene file path; keyword arguments go to :class:`ViewteachEnv`."""
    return ViewteachEnv(scene, **kwargs)


def _register() -> None:
    for env_id, scene in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="viewteach:ViewteachEnv",
                kwargs={"scene": scene},
                vector_entry_point="viewteach:VectorEnv",
            )


_register()
