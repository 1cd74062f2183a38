"""Gymnasium's own env checker on the package's observation and action variants."""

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


if __name__ == "__main__":
    unittest.main()
