"""UnloadVectorEnv's asynchronous pair (send / recv), held-out seeds, close and fork."""

import os
import time
import unittest

import numpy as np

import unload_gym
from unload_gym import Policy, UnloadEnv, UnloadVectorEnv


class Async(unittest.TestCase):
    def test_recv_returns_what_finished_with_infos_at_their_env_ids(self):
        vec = UnloadVectorEnv(3, batch_size=1, observation=("rgb", "mask"))
        vec.reset(seed=0)
        policy = Policy("random-safe")
        vec.send(policy.act_vector(vec))
        seen, received = set(), 0
        # Whichever finishes first comes back first: one long pick may hold an env while
        # the others return several times, so go on until all three came (a deadline,
        # not a count, bounds the wait).
        deadline = time.monotonic() + 60
        while received < 6 or seen != {0, 1, 2}:
            self.assertLess(time.monotonic(), deadline, f"only envs {seen} came back in 60 s")
            received += 1
            obs, rewards, terminated, truncated, info = vec.recv()
            (env_id,) = info["env_id"]
            seen.add(int(env_id))
            self.assertEqual(obs["rgb"].shape, (1, 64, 64, 3))
            self.assertTrue(info["_steps"][env_id] and info["_steps"].sum() == 1)
            self.assertEqual(info["seed"][env_id], env_id)
            mask = obs["mask"][0].reshape(-1).astype(bool)
            np.testing.assert_array_equal(vec.action_masks()[env_id], mask)
            np.testing.assert_array_equal(info["action_mask"][env_id], mask)
            vec.send(policy.act_vector(vec, [env_id]), [env_id])
        self.assertEqual(seen, {0, 1, 2})

    def test_fewer_sent_than_the_batch_are_all_received_and_reset_drops_the_rest(self):
        vec = UnloadVectorEnv(2)
        vec.reset(seed=0)
        vec.send([100], env_ids=[0])
        _, _, _, _, info = vec.recv()
        self.assertEqual(list(info["env_id"]), [0])
        with self.assertRaisesRegex(RuntimeError, "send"):
            vec.recv()
        vec.send([100, 200])
        vec.reset(seed=5)
        vec.step(np.array(Policy("scripted").act_vector(vec)))

    def test_bad_ids_are_clear_errors(self):
        vec = UnloadVectorEnv(2)
        vec.reset(seed=0)
        with self.assertRaisesRegex(ValueError, "twice"):
            vec.send([1, 2], [0, 0])
        with self.assertRaisesRegex(TypeError, "env id"):
            vec.send([1, 2], np.array([True, False]))
        with self.assertRaisesRegex(ValueError, "does not exist"):
            vec.send([1], [7])
        with self.assertRaisesRegex(ValueError, "num_envs"):
            UnloadVectorEnv(0)

    def test_held_out_and_given_seeds_reset_the_vector(self):
        held_out = [unload_gym.held_out_seed("paper", i) for i in range(2)]
        vec = UnloadVectorEnv(2)
        obs, info = vec.reset(seed=held_out)
        self.assertEqual(info["seed"].dtype, np.uint64)
        self.assertEqual([int(s) for s in info["seed"]], held_out)
        np.testing.assert_array_equal(obs[1], UnloadEnv().reset(seed=held_out[1])[0])
        _, info = vec.reset(seed=[3, None])
        self.assertEqual(int(info["seed"][0]), 3)
        self.assertLess(int(info["seed"][1]), 2**63)
        with self.assertRaisesRegex(ValueError, str(2**64 - 1)):
            vec.reset(seed=2**64 - 1)
        single = UnloadEnv()
        self.assertEqual(int(single.reset(seed=held_out[0])[1]["seed"]), held_out[0])

    def test_a_closed_vector_says_so(self):
        vec = UnloadVectorEnv(2)
        vec.reset(seed=0)
        vec.close()
        with self.assertRaisesRegex(RuntimeError, "closed"):
            vec.reset(seed=0)

    def test_a_forked_copy_refuses_instead_of_hanging(self):
        vec = UnloadVectorEnv(2)
        vec.reset(seed=0)
        pid = os.fork()
        if pid == 0:
            try:
                vec.step(np.array([100, 100]))
                os._exit(1)
            except RuntimeError as e:
                os._exit(0 if "another process" in str(e) else 2)
            except BaseException:
                os._exit(3)
        _, status = os.waitpid(pid, 0)
        self.assertEqual(os.waitstatus_to_exitcode(status), 0)
        vec.step(np.array([100, 100]))


if __name__ == "__main__":
    unittest.main()
