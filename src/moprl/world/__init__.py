"""Grid worlds: the map format, batched dynamics, the Gymnasium env and rendering.

:func:`load_world` reads a built-in world (``four-rooms``, ``nine-rooms``,
``l-shape``) or any TOML file; :class:`WorldBatch` steps N copies at once;
:class:`GridWorldEnv` is the single-world Gymnasium view, registered as
``moprl/FourRooms-v0``, ``moprl/NineRooms-v0`` and ``moprl/LShape-v0``.
"""

from moprl.world.core import ACTIONS, CellCode, WorldBatch
from moprl.world.paths import distance, distances_from
from moprl.world.spec import BUILTIN_WORLDS, Cell, Letter, Symbol, World, load_world, loads_world

__all__ = [
    "ACTIONS",
    "BUILTIN_WORLDS",
    "Cell",
    "CellCode",
    "Letter",
    "Symbol",
    "World",
    "WorldBatch",
    "distance",
    "distances_from",
    "load_world",
    "loads_world",
]


def _register() -> None:
    """Register the built-in worlds with Gymnasium (idempotent)."""
    import gymnasium

    for env_id, name in (("moprl/FourRooms-v0", "four-rooms"),
                         ("moprl/NineRooms-v0", "nine-rooms"),
                         ("moprl/LShape-v0", "l-shape")):
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, entry_point="moprl.world.env:GridWorldEnv",
                               kwargs={"world": name})


_register()
