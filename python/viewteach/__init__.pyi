from typing import Any, Sequence, TypedDict

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

# Re-exported as the native module declares them (their signatures are stated once, there).
from ._viewteach import Demo as Demo, Model as Model
from ._viewteach import bundled_scene as bundled_scene, check_scene as check_scene, merge as merge, rl as rl

ENV_IDS: dict[str, str]

StartArg = Sequence[float] | Sequence[Sequence[float]] | NDArray[np.float32] | None

class VectorEnv(gym.vector.VectorEnv[Any, NDArray[np.float32], NDArray[np.float32]]):
    num_envs: int
    observation: str
    scene: str
    task: str
    active_dofs: list[str]
    increment: NDArray[np.float32]
    t_max: int
    r_goal: float
    r_fail: float
    threads: int
    goal_image: NDArray[np.uint8]
    hand_goal: NDArray[np.float32]
    single_observation_space: gym.spaces.Space[Any]
    single_action_space: gym.spaces.Box
    observation_space: gym.spaces.Space[Any]
    action_space: gym.spaces.Box
    def __init__(
        self,
        scene: str,
        num_envs: int,
        *,
        starts: StartArg = None,
        seed: int | None = None,
        threads: int | None = None,
        model: Model | str | None = None,
        demo: Demo | str | None = None,
        observation: str = "image",
    ) -> None: ...
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, NDArray[Any]]]: ...
    def step(
        self, actions: NDArray[np.float32]
    ) -> tuple[Any, NDArray[np.float32], NDArray[np.bool_], NDArray[np.bool_], dict[str, NDArray[Any]]]: ...

class ViewteachEnv(gym.Env[NDArray[np.uint8], NDArray[np.float32]]):
    observation_space: gym.spaces.Box
    action_space: gym.spaces.Box
    def __init__(
        self,
        scene: str = "push",
        *,
        start: Sequence[float] | None = None,
        threads: int | None = 1,
        model: Model | str | None = None,
        demo: Demo | str | None = None,
        render_mode: str | None = None,
    ) -> None: ...
    @property
    def vector_env(self) -> VectorEnv: ...
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.uint8], dict[str, Any]]: ...
    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[np.uint8], float, bool, bool, dict[str, Any]]: ...
    def render(self) -> NDArray[np.uint8] | None: ...

def make(scene: str = "push", **kwargs: Any) -> ViewteachEnv: ...
def scripted_demo(
    scene: str, *, cube: Sequence[float] | None = None, out: str | None = None, threads: int | None = None
) -> Demo: ...
def train(
    scene: str,
    demos: Sequence[str | Demo],
    *,
    out: str | None = None,
    seed: int = 0,
    epochs: int | None = None,
    threads: int | None = None,
) -> Model: ...

class PlayResult(TypedDict):
    status: str
    reached_goal: bool
    success: bool
    steps: int
    final_distance: float
    reward: NDArray[np.float32]
    d_image: NDArray[np.float32]
    d_hand: NDArray[np.float32]
    value: NDArray[np.float32]
    dof: NDArray[np.float32]
    delta: NDArray[np.float32]
    cube: NDArray[np.float32]
    frames: NDArray[np.uint8]

def play(
    model: Model | str,
    *,
    scene: str | None = None,
    cube: Sequence[float] | None = None,
    csv: str | None = None,
    threads: int | None = None,
) -> PlayResult: ...

class EvalResult(TypedDict):
    start: NDArray[np.float32]
    shape: tuple[int, int]
    reached_goal: NDArray[np.bool_]
    success: NDArray[np.bool_]
    steps: NDArray[np.int64]
    final_distance: NDArray[np.float32]
    status: list[str]

def evaluate(
    model: Model | str,
    *,
    scene: str | None = None,
    grid: str | None = None,
    rl_start: tuple[float, float] | None = None,
    out: str | None = None,
    threads: int | None = None,
    shard: str | None = None,
) -> EvalResult: ...

