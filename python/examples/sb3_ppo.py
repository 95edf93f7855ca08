"""PPO from stable-baselines3 on viewteach's vector environment (pixels, CPU).

    pip install stable-baselines3          # brings PyTorch (large: about 2-3 GB with its CUDA wheels)
    python python/examples/sb3_ppo.py [--scene push] [--envs 16] [--timesteps 20000] [--downsample 4]

stable-baselines3 has its own VecEnv API with same-step autoreset (the final observation in
``info["terminal_observation"]``); viewteach.VectorEnv follows Gymnasium's next-step autoreset.
The adapter below converts: when a slot's episode ends it resets that slot at once with
``reset(options={"reset_mask": ...})`` (which touches no other slot). Observations are
downsampled (every 4th pixel by default) and given a channel axis so that SB3's CnnPolicy
(NatureCNN) runs at a useful speed on 2 cores. This is a demonstration of the plumbing, not a
tuned agent: the paper's method (PCA + a small actor-critic) is `viewteach.train` / `viewteach.rl`.

Run here (stable-baselines3 2.9.2, torch from PyPI, 2 shared cores, other jobs running):
`--envs 8 --timesteps 2048 --threads 2` finished 4 PPO iterations in 75 s (27 env-steps/s,
dominated by the CNN on CPU; the environment alone steps far faster, see benchmark.py).
"""

import argparse
import time

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecEnv

import viewteach


class SB3Adapter(VecEnv):
    """A viewteach.VectorEnv as a stable-baselines3 VecEnv."""

    def __init__(self, scene, n, seed, threads, downsample):
        self.env = viewteach.VectorEnv(scene, n, seed=seed, threads=threads)
        self.k = downsample
        h, w = self.env.single_observation_space.shape
        obs_space = gym.spaces.Box(0, 255, (h // downsample, w // downsample, 1), np.uint8)
        super().__init__(n, obs_space, self.env.single_action_space)
        self._actions = None
        self._seed = seed

    def _obs(self, obs):
        return np.ascontiguousarray(obs[:, :: self.k, :: self.k, None])

    def reset(self):
        obs, _ = self.env.reset(seed=self._seed)
        self._seed = None
        return self._obs(obs)

    def step_async(self, actions):
        self._actions = np.asarray(actions, np.float32)

    def step_wait(self):
        obs, rew, term, trunc, info = self.env.step(self._actions)
        done = term | trunc
        infos = [{"success": bool(info["success"][i])} for i in range(self.num_envs)]
        obs = self._obs(obs)
        if done.any():
            for i in np.flatnonzero(done):
                infos[i]["terminal_observation"] = obs[i].copy()
                infos[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
            fresh, _ = self.env.reset(options={"reset_mask": done})
            obs[done] = self._obs(fresh)[done]
        return obs, rew, done, infos

    def close(self):
        self.env.close()

    def get_attr(self, attr_name, indices=None):
        return [getattr(self.env, attr_name)] * len(self._idx(indices))

    def set_attr(self, attr_name, value, indices=None):
        setattr(self.env, attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        raise NotImplementedError("viewteach sub-environments are not Python objects")

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._idx(indices))

    def _idx(self, indices):
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else indices


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="push")
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--timesteps", type=int, default=20_000)
    ap.add_argument("--downsample", type=int, default=4)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    venv = SB3Adapter(a.scene, a.envs, a.seed, a.threads, a.downsample)
    model = PPO("CnnPolicy", venv, n_steps=64, batch_size=256, n_epochs=4, learning_rate=3e-4, seed=a.seed, verbose=1)
    t0 = time.perf_counter()
    model.learn(total_timesteps=a.timesteps)
    secs = time.perf_counter() - t0
    print(f"PPO: {a.timesteps} env-steps in {secs:.1f} s ({a.timesteps / secs:.0f} env-steps/s including learning)")
    obs = venv.reset()
    ret = np.zeros(a.envs)
    for _ in range(venv.env.t_max):
        act, _ = model.predict(obs, deterministic=True)
        obs, r, done, infos = venv.step(act)
        ret += r
    print(f"deterministic policy, one t_max of steps: mean summed reward {ret.mean():.3f}")


if __name__ == "__main__":
    main()
