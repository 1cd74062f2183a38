"""The Rust layer itself (unload_gym._core) meets bad input with exceptions, not aborts."""

import unittest

from unload_gym import _core


class Core(unittest.TestCase):
    def test_bad_calls_raise_python_exceptions(self):
        sim = _core.Simulator()
        with self.assertRaisesRegex(RuntimeError, "reset"):
            sim.step(0)
        with self.assertRaisesRegex(RuntimeError, "reset"):
            _core.Policy("scripted").act(sim)
        sim.reset(0)
        with self.assertRaisesRegex(ValueError, "outside"):
            sim.step(-5)
        with self.assertRaises(OverflowError):
            sim.step(2**70)
        with self.assertRaises(OverflowError):
            sim.reset(-1)
        with self.assertRaisesRegex(ValueError, "num_envs"):
            _core.VectorSimulator(0)
        vec = _core.VectorSimulator(2)
        with self.assertRaisesRegex(ValueError, "one seed per simulator"):
            vec.reset([1])
        with self.assertRaisesRegex(RuntimeError, "reset"):
            vec.step([0, 0])
        vec.reset([1, 2])
        with self.assertRaisesRegex(ValueError, "one action per simulator"):
            vec.step([0])
        with self.assertRaisesRegex(ValueError, "scene"):
            _core.Simulator(scene="moon")
        sim.step(_core.Policy("scripted").act(sim))


if __name__ == "__main__":
    unittest.main()
