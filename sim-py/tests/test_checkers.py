"""Other people's checkers: Gymnasium's and Stable-Baselines3's env checks, a short SB3 DQN."""

import unittest
import warnings

import gymnasium
from gymnasium.utils.env_checker import check_env as gymnasium_check_env


class Checkers(unittest.TestCase):
    def test_gymnasium_check_env_passes(self):
        for kwargs in ({}, {"observation": ("rgb", "depth", "points", "mask")},
                       {"action": "multi-discrete", "scene": "mixed"}):
            with self.subTest(**kwargs), warnings.catch_warnings():
                warnings.simplefilter("error")
                gymnasium_check_env(gymnasium.make("unload/Unload-v0", **kwargs).unwrapped)

    def test_stable_baselines3_check_env_passes(self):
        from stable_baselines3.common.env_checker import check_env

        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(gymnasium.make("unload/Unload-v0"))

    def test_a_short_stable_baselines3_dqn_run_reaches_its_end(self):
        import torch
        from stable_baselines3 import DQN

        torch.set_num_threads(1)
        env = gymnasium.make("unload/Unload-v0")
        model = DQN("CnnPolicy", env, buffer_size=500, learning_starts=100, batch_size=8,
                    train_freq=4, seed=0, verbose=0)
        model.learn(total_timesteps=300)
        self.assertEqual(model.num_timesteps, 300)
        obs, _ = env.reset(seed=0)
        action, _ = model.predict(obs, deterministic=True)
        self.assertTrue(env.action_space.contains(int(action)))


if __name__ == "__main__":
    unittest.main()
