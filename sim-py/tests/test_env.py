"""unload/Unload-v0: spaces, episodes, determinism, options and bad input."""

import unittest

import gymnasium
import numpy as np

import unload_gym
from unload_gym import Policy


def make(**kwargs):
    return gymnasium.make("unload/Unload-v0", **kwargs)


def play(env, policy, seed):
    """Plays one episode; returns the observations, rewards and the last info."""
    obs, info = env.reset(seed=seed)
    observations, rewards = [obs], []
    while True:
        obs, reward, terminated, truncated, info = env.step(policy.act(env))
        observations.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            return observations, rewards, info, (terminated, truncated)


class Episodes(unittest.TestCase):
    def test_a_scripted_episode_clears_the_wall_and_info_counts_it(self):
        env = make()
        self.assertEqual(env.observation_space, gymnasium.spaces.Box(0, 255, (64, 64, 3), np.uint8))
        self.assertEqual(env.action_space, gymnasium.spaces.Discrete(4096))
        observations, rewards, info, (terminated, truncated) = play(env, Policy("scripted"), 3)
        self.assertTrue(terminated)
        self.assertFalse(truncated)
        self.assertEqual(info["parcels"], 42)
        self.assertGreaterEqual(info["picks"], 40)
        self.assertEqual(info["steps"], len(rewards))
        self.assertAlmostEqual(info["return"], sum(rewards), places=3)
        for key in ("failures", "disturbed", "fallen", "out_of_workspace", "pick_rate"):
            self.assertIn(key, info)
        self.assertEqual(info["step"]["remaining"], 0)
        self.assertTrue(all(env.observation_space.contains(o) for o in observations))

    def test_the_same_seed_and_actions_give_the_same_episode(self):
        first = play(make(), Policy("random-safe", seed=9), 5)
        second = play(make(), Policy("random-safe", seed=9), 5)
        self.assertEqual(len(first[0]), len(second[0]))
        for a, b in zip(first[0], second[0]):
            np.testing.assert_array_equal(a, b)
        self.assertEqual(first[1], second[1])
        other = make().reset(seed=6)[0]
        self.assertFalse(np.array_equal(first[0][0], other))

    def test_a_step_after_the_end_raises_until_reset(self):
        env = make()
        play(env, Policy("scripted"), 1)
        with self.assertRaisesRegex(RuntimeError, "call reset"):
            env.step(0)
        env.reset(seed=1)
        env.step(Policy("scripted").act(env))

    def test_binary_reward_pays_one_per_pick_and_vertical_more_for_high_picks(self):
        _, binary, info, _ = play(make(reward="binary"), Policy("scripted"), 2)
        self.assertEqual(sum(binary), info["picks"])
        _, vertical, _, _ = play(make(reward="vertical"), Policy("scripted"), 2)
        self.assertGreater(sum(vertical), sum(binary))

    def test_reset_without_a_seed_draws_training_seeds_from_the_env_generator(self):
        env = make()
        env.reset(seed=4)
        a = env.reset()[1]["seed"]
        env.reset(seed=4)
        b = env.reset()[1]["seed"]
        self.assertEqual(a, b)
        self.assertLess(a, 2**63)
        self.assertEqual(unload_gym.held_out_seed("mixed", 3), 2**63 + 2**56 + 3)


class Options(unittest.TestCase):
    def test_all_planes_come_with_their_shapes_and_the_mask_is_w_i(self):
        env = make(observation=("rgb", "depth", "points", "mask"))
        obs, info = env.reset(seed=0)
        self.assertTrue(env.observation_space.contains(obs))
        self.assertEqual(obs["depth"].shape, (64, 64))
        self.assertEqual(obs["points"].shape, (64, 64, 3))
        np.testing.assert_array_equal(obs["mask"].reshape(-1).astype(bool), info["action_mask"])
        np.testing.assert_array_equal(obs["rgb"], make().reset(seed=0)[0])
        seen = obs["depth"] > 0
        self.assertTrue(seen.any() and not seen.all())
        np.testing.assert_array_equal(np.any(obs["points"] != 0, axis=-1), seen)
        self.assertTrue(obs["mask"][seen].any() and not obs["mask"][~seen].any())

    def test_a_multi_discrete_action_is_the_pixel_row_then_column(self):
        flat, pair = make(), make(action="multi-discrete")
        self.assertEqual(pair.action_space, gymnasium.spaces.MultiDiscrete([64, 64]))
        flat.reset(seed=8)
        pair.reset(seed=8)
        index = Policy("scripted").act(flat)
        a = flat.step(index)
        b = pair.step(np.array(divmod(index, 64)))
        np.testing.assert_array_equal(a[0], b[0])
        self.assertEqual(a[1], b[1])

    def test_the_failed_face_mask_only_ever_narrows_the_mask_after_failed_picks(self):
        # The same seed and actions with and without the mask: the masked env's mask is
        # the plain one's with pixels left out, after some failed pick.
        plain = make(scene="mixed", observation=("rgb", "mask"))
        masked = make(scene="mixed", observation=("rgb", "mask"), mask_failed=True)
        (a, _), (b, _) = plain.reset(seed=3), masked.reset(seed=3)
        rng = np.random.default_rng(0)
        narrowed, terminated = 0, False
        while not terminated:
            self.assertTrue(np.all(b["mask"] <= a["mask"]))
            narrowed += int(np.any(b["mask"] < a["mask"]))
            inside = np.flatnonzero(b["mask"])
            # W_I can empty before the last parcel is gone: any pixel then.
            action = int(rng.choice(inside)) if inside.size else 0
            a, _, done_a, _, _ = plain.step(action)
            b, _, terminated, _, _ = masked.step(action)
            self.assertEqual(done_a, terminated)
        self.assertGreater(narrowed, 0)
        with self.assertRaisesRegex(TypeError, "mask_failed"):
            make(mask_failed=1)

    def test_the_face_centre_aim_takes_the_centre_where_the_arm_reaches_it(self):
        # The same seed and choices with and without the aim: the aimed env picks
        # elsewhere than chosen at some step, and only where the arm reaches it.
        keys = dict(scene="mixed", approaches=["front", "top"])
        plain = make(**keys)
        aimed = make(**keys, reach_check=True, aim="face_centre")
        plain.reset(seed=3)
        aimed.reset(seed=3)
        rng = np.random.default_rng(1)
        moved, approaches = 0, set()
        for _ in range(8):
            inside = np.flatnonzero(aimed.unwrapped.action_masks())
            if not inside.size:
                break
            action = int(rng.choice(inside))
            approaches.add(action // 4096)
            _, _, done, _, info = aimed.step(action)
            taken = info["step"]["action"]
            if taken != action:
                moved += 1
                self.assertEqual(taken // 4096, action // 4096, "the aim keeps the approach")
            _, _, plain_done, _, plain_info = plain.step(action)
            self.assertEqual(plain_info["step"]["action"], action)
            if done or plain_done:
                break
        self.assertGreater(moved, 0)
        self.assertEqual(approaches, {0, 1}, "both approaches were tried")

    def test_reachable_plans_the_pick_with_the_reach_check_only(self):
        env = make(scene="mixed", reach_check=True)
        env.reset(seed=3)
        reachable = env.unwrapped.reachable
        self.assertFalse(reachable(0), "the top-left corner sees nothing to pick")
        self.assertTrue(reachable(Policy("scripted").act(env)))
        with self.assertRaisesRegex(ValueError, "outside Discrete"):
            reachable(4096)
        plain = make()
        plain.reset(seed=0)
        with self.assertRaisesRegex(RuntimeError, "reach_check=True"):
            plain.unwrapped.reachable(0)

    def test_an_aim_needs_the_reach_check_and_a_known_name(self):
        with self.assertRaisesRegex(ValueError, "needs reach_check"):
            make(aim="face_centre")
        with self.assertRaisesRegex(ValueError, "face_centre"):
            make(reach_check=True, aim="middle")
        with self.assertRaisesRegex(TypeError, "aim"):
            make(reach_check=True, aim=1)
        with self.assertRaisesRegex(TypeError, "reach_check"):
            make(reach_check="yes")

    def test_rgb_array_renders_the_full_picture(self):
        env = make(render_mode="rgb_array")
        env.reset(seed=0)
        frame = env.render()
        self.assertEqual(frame.shape, (720, 1280, 3))
        self.assertEqual(frame.dtype, np.uint8)
        self.assertGreater(frame.std(), 10)

    def test_the_scene_families_differ(self):
        walls = {s: make(scene=s).reset(seed=0)[1]["parcels"] for s in ("paper", "mixed")}
        self.assertEqual(walls["paper"], 42)
        self.assertNotEqual(walls["mixed"], 42)
        self.assertEqual(make(scene="messy").reset(seed=0)[1]["scene"], "messy")


class Approaches(unittest.TestCase):
    def test_each_approach_is_a_block_of_4096_actions_with_the_same_mask(self):
        env = make(scene="messy", approaches=("front", "top"))
        raw = env.unwrapped
        self.assertEqual(raw.approaches, ("front", "top"))
        self.assertEqual(env.action_space, gymnasium.spaces.Discrete(2 * 4096))
        obs, info = env.reset(seed=unload_gym.held_out_seed("messy", 0))
        mask = raw.action_masks()
        self.assertEqual(mask.shape, (2 * 4096,))
        np.testing.assert_array_equal(mask[:4096], mask[4096:])
        np.testing.assert_array_equal(info["action_mask"], mask)
        pixel = int(np.flatnonzero(mask[:4096])[0])
        _, _, _, _, info = env.step(4096 + pixel)
        self.assertEqual(info["step"]["approach"], "top")
        self.assertEqual(info["step"]["action"], 4096 + pixel)
        with self.assertRaisesRegex(ValueError, "outside Discrete\\(8192\\)"):
            env.step(2 * 4096)
        multi = make(action="multi-discrete", approaches=("front", "top", "normal"))
        self.assertEqual(multi.action_space, gymnasium.spaces.MultiDiscrete([3, 64, 64]))
        multi.reset(seed=0)
        _, _, _, _, info = multi.step(np.array([2, 20, 30]))
        self.assertEqual(info["step"]["approach"], "normal")
        with self.assertRaisesRegex(ValueError, "approach 3"):
            multi.step(np.array([3, 20, 30]))

    def test_bad_approach_lists_are_clear_errors(self):
        with self.assertRaisesRegex(ValueError, "unknown approach \"side\""):
            make(approaches=("side",))
        with self.assertRaisesRegex(ValueError, "approaches is empty"):
            make(approaches=())
        with self.assertRaisesRegex(ValueError, "twice"):
            make(approaches=("top", "top"))
        with self.assertRaisesRegex(TypeError, "approaches"):
            make(approaches=(1,))


class BadInput(unittest.TestCase):
    def setUp(self):
        self.env = make()
        self.env.reset(seed=0)

    def test_an_action_outside_the_space_is_a_value_error(self):
        for action in (4096, -1, 10**30):
            with self.assertRaisesRegex(ValueError, "outside Discrete\\(4096\\)"):
                self.env.step(action)
        with self.assertRaisesRegex(ValueError, "shape"):
            self.env.step(np.array([1, 2]))

    def test_a_wrong_dtype_is_a_type_error(self):
        for action in (3.0, "7", None, True, np.float32(2)):
            with self.assertRaisesRegex(TypeError, "must be an integer"):
                self.env.step(action)
        pair = make(action="multi-discrete")
        pair.reset(seed=0)
        with self.assertRaisesRegex(TypeError, "integers"):
            pair.step(np.array([1.5, 2.0]))
        with self.assertRaisesRegex(ValueError, "outside MultiDiscrete"):
            pair.step(np.array([64, 0]))

    def test_the_env_survives_bad_actions(self):
        for action in (5000, 2.5):
            with self.assertRaises((ValueError, TypeError)):
                self.env.step(action)
        self.env.step(Policy("scripted").act(self.env))

    def test_unknown_or_bad_keywords_are_clear_errors(self):
        with self.assertRaisesRegex(TypeError, "colour"):
            make(colour="red")
        with self.assertRaisesRegex(ValueError, "paper"):
            make(scene="pyramid")
        with self.assertRaisesRegex(ValueError, "binary"):
            make(reward="golden")
        with self.assertRaisesRegex(ValueError, "planes"):
            make(observation=("rgb", "infrared"))
        with self.assertRaisesRegex(ValueError, "discrete"):
            make(action="continuous")
        with self.assertRaisesRegex(ValueError, "render_mode"):
            make(render_mode="ansi")
        with self.assertRaisesRegex(ValueError, "random-safe"):
            Policy("greedy")

    def test_bad_seeds_are_clear_errors(self):
        with self.assertRaisesRegex(ValueError, "seed"):
            self.env.reset(seed=-1)
        with self.assertRaisesRegex(ValueError, "seed"):
            self.env.reset(seed=2**64)
        with self.assertRaisesRegex(TypeError, "seed"):
            self.env.reset(seed=1.5)

    def test_a_step_before_the_first_reset_is_a_clear_error(self):
        raw = unload_gym.UnloadEnv()
        with self.assertRaisesRegex(RuntimeError, "reset"):
            raw.step(0)


if __name__ == "__main__":
    unittest.main()
