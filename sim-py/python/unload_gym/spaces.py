"""The observation and action spaces, and the checks that turn bad input into clear errors."""

from __future__ import annotations

import numbers

import numpy as np
from gymnasium import spaces

from ._core import MAX_DEPTH, NUM_ACTIONS, OBS_SIZE, POINT_BOUND

#: The planes an observation can carry.
PLANES = ("rgb", "depth", "points", "mask")
#: The action spaces by name.
ACTIONS = ("discrete", "multi-discrete")


def plane_space(name: str) -> spaces.Box:
    """The space of one plane of a 64 x 64 observation."""
    side = (OBS_SIZE, OBS_SIZE)
    if name == "rgb":
        return spaces.Box(0, 255, side + (3,), np.uint8)
    if name == "depth":
        return spaces.Box(0.0, MAX_DEPTH, side, np.float32)
    if name == "points":
        return spaces.Box(-POINT_BOUND, POINT_BOUND, side + (3,), np.float32)
    return spaces.Box(0, 1, side, np.uint8)


def check_planes(observation) -> tuple[str, ...]:
    """The planes asked for, or a ValueError that lists the valid ones."""
    names = (observation,) if isinstance(observation, str) else tuple(observation)
    unknown = [n for n in names if n not in PLANES]
    if unknown or not names or len(set(names)) != len(names):
        raise ValueError(
            f"observation={observation!r}: give one or more distinct planes of {PLANES}"
        )
    return names


def observation_space(planes: tuple[str, ...]) -> spaces.Space:
    """A Box for RGB alone (the agent's observation), a Dict for several planes."""
    if planes == ("rgb",):
        return plane_space("rgb")
    return spaces.Dict({name: plane_space(name) for name in planes})


def action_space(action: str, channels: int = 1) -> spaces.Space:
    """Over `channels` approaches: Discrete(channels * 4096) over flat indices
    approach * 4096 + v * 64 + u, or MultiDiscrete([64, 64]) as (v, u) for one approach
    and MultiDiscrete([channels, 64, 64]) as (approach, v, u) for several."""
    if action == "discrete":
        return spaces.Discrete(channels * NUM_ACTIONS)
    if action == "multi-discrete":
        lead = [] if channels == 1 else [channels]
        return spaces.MultiDiscrete(lead + [OBS_SIZE, OBS_SIZE])
    raise ValueError(f"action={action!r}: use one of {ACTIONS}")


def spaces_of(
    observation, action: str, channels: int = 1
) -> tuple[tuple[str, ...], spaces.Space, spaces.Space]:
    """The planes, the observation space and the action space of the keywords
    ``observation`` and ``action`` (of one environment with `channels` approaches)."""
    planes = check_planes(observation)
    return planes, observation_space(planes), action_space(action, channels)


def observation(raw: dict, planes: tuple[str, ...], batch: int | None = None):
    """The observation (or a batch of them) from the simulator's bytearrays."""
    lead = () if batch is None else (batch,)
    side = lead + (OBS_SIZE, OBS_SIZE)
    shapes = {"rgb": side + (3,), "depth": side, "points": side + (3,), "mask": side}
    dtypes = {"rgb": np.uint8, "depth": np.float32, "points": np.float32, "mask": np.uint8}
    arrays = {
        name: np.frombuffer(raw[name], dtypes[name]).reshape(shapes[name]) for name in planes
    }
    return arrays["rgb"] if planes == ("rgb",) else arrays


def integer(value, what: str) -> int:
    """An integer from a Python or NumPy integer (not a bool), else a TypeError."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{what} must be an integer, got {type(value).__name__} {value!r}")
    return int(value)


def flag(value, what: str) -> bool:
    """A bool from a Python or NumPy bool, else a TypeError."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{what} must be True or False, got {type(value).__name__} {value!r}")
    return bool(value)


def name(value, what: str) -> str:
    """A str, else a TypeError (the simulator checks which names it takes)."""
    if not isinstance(value, str):
        raise TypeError(f"{what} must be a name (str), got {type(value).__name__} {value!r}")
    return value


def action_index(action, kind: str, channels: int = 1) -> int:
    """The flat index (approach * 4096 + v * 64 + u) of one action of the space `kind`
    over `channels` approaches, or a clear TypeError/ValueError."""
    all_actions = channels * NUM_ACTIONS
    if kind == "discrete":
        if isinstance(action, np.ndarray):
            if action.shape != ():
                raise ValueError(
                    f"a Discrete({all_actions}) action is one integer, got an array of "
                    f"shape {action.shape}"
                )
            action = action[()]
        index = integer(action, "a Discrete action")
        if not 0 <= index < all_actions:
            raise ValueError(
                f"action {index} is outside Discrete({all_actions}): an index approach * "
                f"{NUM_ACTIONS} + v * {OBS_SIZE} + u in 0..{all_actions - 1}"
            )
        return index
    parts = np.asarray(action)
    shape = (2,) if channels == 1 else (3,)
    if parts.shape != shape:
        form = "(v, u)" if channels == 1 else "(approach, v, u)"
        raise ValueError(
            f"a MultiDiscrete action of this env is {form}, got shape {parts.shape}"
        )
    if not np.issubdtype(parts.dtype, np.integer):
        raise TypeError(f"a MultiDiscrete action must hold integers, got dtype {parts.dtype}")
    c, v, u = (0, *(int(x) for x in parts)) if channels == 1 else (int(x) for x in parts)
    if not (0 <= v < OBS_SIZE and 0 <= u < OBS_SIZE):
        raise ValueError(
            f"action (v={v}, u={u}) is outside MultiDiscrete([{OBS_SIZE}, {OBS_SIZE}]): "
            f"row and column are 0..{OBS_SIZE - 1}"
        )
    if not 0 <= c < channels:
        raise ValueError(f"approach {c} is outside this env's {channels} approaches")
    return c * NUM_ACTIONS + v * OBS_SIZE + u


def seed_value(seed, what: str = "seed") -> int:
    """A seed as the simulator takes it (0 <= seed < 2**64), else a clear error."""
    seed = integer(seed, what)
    if not 0 <= seed < 2**64:
        raise ValueError(f"{what} must be in 0..2**64 - 1, got {seed}")
    return seed


def info_with_mask(info: dict, mask: np.ndarray, channels: int = 1) -> dict:
    """The simulator's info with the W_I mask of the observation over the flat actions
    of `channels` approaches, and the seed as uint64 (held-out seeds have bit 63 set,
    beyond int64)."""
    info["seed"] = np.uint64(info["seed"])
    info["action_mask"] = action_mask(mask, channels)
    return info


def action_mask(mask: np.ndarray, channels: int = 1) -> np.ndarray:
    """The per-pixel W_I mask as one over the flat actions: the same on every approach."""
    return np.tile(mask.astype(bool), channels)


def approach_names(approaches) -> list[str] | None:
    """The approach names as the simulator takes them (None: its default), or a
    TypeError for something that is not a list of names."""
    if approaches is None:
        return None
    names = [approaches] if isinstance(approaches, str) else list(approaches)
    if not all(isinstance(n, str) for n in names):
        raise TypeError(f"approaches must be names such as ('front', 'top'), got {approaches!r}")
    return names
