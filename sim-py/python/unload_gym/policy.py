"""The simulator's built-in policies, to compare a Python agent with."""

from __future__ import annotations

from . import _core

#: The policies by name (the simulator's list of those Python can run).
KINDS = tuple(_core.POLICIES)


class Policy:
    """A built-in policy acting on an :class:`UnloadEnv` or an :class:`UnloadVectorEnv`.

    ``scripted`` reads the ground-truth segmentation (privileged), ``heuristic`` sees only
    the observation, ``random`` picks any pixel and ``random-safe`` a pixel inside W_I.
    The random ones draw from ``seed`` (sub-environment i of a vector from ``seed + i``).
    Actions are pixel indices (Discrete); for a MultiDiscrete env use ``divmod(a, 64)``.
    """

    def __init__(self, kind: str, seed: int = 0):
        self._policy = _core.Policy(kind, seed)

    @property
    def kind(self) -> str:
        return self._policy.kind

    def act(self, env) -> int:
        """The action for the current observation of ``env`` (a wrapped env is unwrapped)."""
        return self._policy.act(env.unwrapped.simulator)

    def act_vector(self, env, env_ids=None) -> list[int]:
        """One action per sub-environment of a vector env (or per id of ``env_ids``)."""
        ids = None if env_ids is None else [int(i) for i in env_ids]
        return self._policy.act_vector(env.unwrapped.simulator, ids)
