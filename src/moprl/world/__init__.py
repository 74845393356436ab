"""Grid worlds: the map format, batched dynamics, the Gymnasium env and rendering.

:func:`load_world` reads a built-in world (``four-rooms``, ``nine-rooms``,
``l-shape``) or any TOML file; :class:`WorldBatch` steps N copies at once;
:class:`~moprl.world.env.GridWorldEnv` is the single-world Gymnasium view, registered as
``moprl/FourRooms-v0``, ``moprl/NineRooms-v0`` and ``moprl/LShape-v0``.
"""

from moprl.world.core import ACTIONS, CellCode, WorldBatch, rooms_near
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
    "rooms_near",
]
