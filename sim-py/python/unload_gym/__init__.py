"""The robotic unloading task as a Gymnasium environment, simulated in Rust.

``gymnasium.make("unload/Unload-v0")`` gives one environment;
``gymnasium.make_vec("unload/Unload-v0", num_envs=N, vectorization_mode="vector_entry_point")``
gives N simulators stepped on Rust threads. See docs/python.md for the spaces and the info.
"""

import gymnasium

from ._core import NUM_ACTIONS, OBS_SIZE, SCENES, held_out_seed, training_seed
from .env import UnloadEnv
from .policy import Policy
from .vector_env import UnloadVectorEnv

__all__ = [
    "NUM_ACTIONS",
    "OBS_SIZE",
    "SCENES",
    "Policy",
    "UnloadEnv",
    "UnloadVectorEnv",
    "held_out_seed",
    "training_seed",
]

gymnasium.register(
    id="unload/Unload-v0",
    entry_point="unload_gym.env:UnloadEnv",
    vector_entry_point="unload_gym.vector_env:UnloadVectorEnv",
)
