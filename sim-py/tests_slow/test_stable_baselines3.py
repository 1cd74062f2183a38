"""Stable-Baselines3 on the package (the slow tier: SB3 imports torch, whose Python module
needs the CUDA libraries even on a CPU): its env checker and a short DQN run."""

import unittest
import warnings

import gymnasium
import unload_gym  # noqa: F401  (registers unload/Unload-v0)


class StableBaselines3(unittest.TestCase):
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
