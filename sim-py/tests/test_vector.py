"""UnloadVectorEnv: the same episodes as single envs, next-step autoreset, bad input."""

import unittest

import gymnasium
import numpy as np

from unload_gym import Policy, UnloadEnv


def make_vec(n, **kwargs):
    return gymnasium.make_vec(
        "unload/Unload-v0", num_envs=n, vectorization_mode="vector_entry_point", **kwargs
    )


class Vector(unittest.TestCase):
    def test_sub_environment_i_plays_the_single_env_episode_of_seed_plus_i(self):
        vec = make_vec(3)
        self.assertEqual(vec.observation_space.shape, (3, 64, 64, 3))
        obs, info = vec.reset(seed=20)
        singles = [UnloadEnv() for _ in range(3)]
        for i, env in enumerate(singles):
            np.testing.assert_array_equal(obs[i], env.reset(seed=20 + i)[0])
        self.assertEqual(list(info["seed"]), [20, 21, 22])
        policy = Policy("random-safe", seed=1)
        for _ in range(6):
            actions = np.array(policy.act_vector(vec))
            obs, rewards, terminated, truncated, info = vec.step(actions)
            for i, env in enumerate(singles):
                single = env.step(int(actions[i]))
                np.testing.assert_array_equal(obs[i], single[0])
                self.assertEqual(rewards[i], single[1])
                self.assertEqual(terminated[i], single[2])
            self.assertFalse(truncated.any())

    def test_the_step_after_an_episode_ends_resets_that_env_only(self):
        vec = make_vec(2)
        vec.reset(seed=0)
        policy = Policy("random-safe")
        ended = None
        for _ in range(200):
            obs, rewards, terminated, _, info = vec.step(np.array(policy.act_vector(vec)))
            if terminated.sum() == 1:
                ended = int(np.argmax(terminated))
                break
        self.assertIsNotNone(ended, "no episode ended alone within 200 steps")
        self.assertEqual(info["step"]["remaining"][ended], 0)
        obs, rewards, terminated, _, info = vec.step(np.array(policy.act_vector(vec)))
        self.assertEqual(rewards[ended], 0.0)
        self.assertFalse(terminated[ended])
        self.assertEqual(info["steps"][ended], 0)
        self.assertNotEqual(info["seed"][ended], ended)  # the reset seeds were 0 and 1
        self.assertLess(info["seed"][ended], 2**63)
        other = 1 - ended
        self.assertGreater(info["steps"][other], 0)

    def test_the_same_seed_gives_the_same_autoreset_seeds(self):
        def seeds_after_episodes():
            vec = make_vec(2, reward="binary")
            vec.reset(seed=7)
            policy, seen = Policy("scripted"), []
            while len(seen) < 4:
                _, _, _, _, info = vec.step(np.array(policy.act_vector(vec)))
                seen.extend(int(s) for s, n in zip(info["seed"], info["steps"]) if n == 0)
            return seen

        self.assertEqual(seeds_after_episodes(), seeds_after_episodes())

    def test_the_aim_reaches_the_sub_environments(self):
        keys = dict(scene="mixed", observation=("rgb", "mask"), reach_check=True, aim="face_centre")
        vec = make_vec(1, **keys)
        aimed = UnloadEnv(**keys)
        plain = UnloadEnv(scene="mixed", observation=("rgb", "mask"))
        obs = vec.reset(seed=3)[0]
        b = aimed.reset(seed=3)[0]
        plain.reset(seed=3)
        rng = np.random.default_rng(1)
        differs = 0
        for _ in range(6):
            np.testing.assert_array_equal(obs["rgb"][0], b["rgb"])
            inside = np.flatnonzero(b["mask"])
            if not inside.size:
                break
            action = int(rng.choice(inside))
            obs, _, done, _, _ = vec.step(np.array([action]))
            b, _, terminated, _, _ = aimed.step(action)
            a, _, plain_done, _, _ = plain.step(action)
            differs += int(np.any(a["rgb"] != b["rgb"]))
            if terminated or plain_done:
                break
        self.assertGreater(differs, 0)

    def test_the_failed_face_mask_reaches_the_sub_environments(self):
        planes = ("rgb", "mask")
        vec = make_vec(1, scene="mixed", observation=planes, mask_failed=True)
        masked = UnloadEnv(scene="mixed", observation=planes, mask_failed=True)
        plain = UnloadEnv(scene="mixed", observation=planes)
        obs = vec.reset(seed=3)[0]["mask"][0]
        a, b = plain.reset(seed=3)[0]["mask"], masked.reset(seed=3)[0]["mask"]
        rng = np.random.default_rng(0)
        narrowed, terminated = 0, False
        while not terminated:
            np.testing.assert_array_equal(obs, b)
            narrowed += int(np.any(b < a))
            inside = np.flatnonzero(b)
            action = int(rng.choice(inside)) if inside.size else 0
            obs = vec.step(np.array([action]))[0]["mask"][0]
            a = plain.step(action)[0]["mask"]
            b, _, terminated, _, _ = masked.step(action)
            b = b["mask"]
        self.assertGreater(narrowed, 0)

    def test_bad_actions_are_clear_errors_and_leave_the_vector_usable(self):
        vec = make_vec(2)
        vec.reset(seed=0)
        with self.assertRaisesRegex(ValueError, "shape"):
            vec.step(np.array([1, 2, 3]))
        with self.assertRaisesRegex(ValueError, "outside"):
            vec.step(np.array([1, 4096]))
        with self.assertRaisesRegex(TypeError, "integer"):
            vec.step(np.array([1.0, 2.0]))
        vec.step(np.array(Policy("scripted").act_vector(vec)))
        with self.assertRaisesRegex(ValueError, "seeds"):
            vec.reset(seed=[1, 2, 3])


if __name__ == "__main__":
    unittest.main()
