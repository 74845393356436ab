"""What the methods share: the grid world behind a domain, or a clear refusal."""

from __future__ import annotations

from moprl.domains.base import Domain
from moprl.domains.grid import GridDomain
from moprl.errors import MoprlError
from moprl.world.spec import World


def grid_world(method: str, target: World | Domain) -> World:
    """The grid world a method runs on: ``target`` itself, or a grid domain's world.

    :raises MoprlError: for any other domain (the method needs the map).
    """
    if isinstance(target, World):
        return target
    if isinstance(target, GridDomain):
        return target.world
    raise MoprlError(f"method {method!r} needs a grid world (it builds its regions and "
                     f"policy inputs from the map's cells); domain {target.name!r} is not "
                     "one: use MOPRL (moprl-small) on it")
