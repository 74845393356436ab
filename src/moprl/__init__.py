"""moprl: multi-objective planning over reinforcement-learned subtasks.

moprl implements MOPRL ("Combining Multi-Objective Planning with Reinforcement
Learning to Solve Complex Tasks in Environments with Sparse Rewards", master
thesis, 2023): learn one policy per subtask of a grid world with moving
obstacles, plan over the product of the subtask graph and the automaton of a
finite-trace LTL task for every Pareto-optimal (success probability, cost)
sequence of subtasks, and run the chosen sequence as a controller.

Importing the package registers the built-in worlds with Gymnasium
(``moprl/FourRooms-v0``, ``moprl/NineRooms-v0``, ``moprl/LShape-v0``, entry point
:class:`moprl.world.env.GridWorldEnv`), as ``import minigrid`` does; it imports
nothing heavier than Gymnasium (never torch). Before that it pins the numerics
(:mod:`moprl.numerics`: the same seed gives the same numbers on any x86-64 CPU with
AVX2). Import the concept modules
(:mod:`moprl.world`, :mod:`moprl.tasks`, :mod:`moprl.planning`) directly.
"""

# Numerics first: the libraries below read their kernel choices from the environment
# when they load (moprl.numerics; MOPRL_NUMERICS=native leaves them alone).
import contextlib as _contextlib

from moprl import numerics as _numerics

with _contextlib.suppress(_numerics.NumericsError):  # reported where it matters (CLI: 2)
    _numerics.pin()

from moprl import memory as _memory

_memory.keep_freed_memory()  # freed blocks reused, not unmapped (moprl.memory)

# Lazy imports: gymnasium is imported where the environments are registered.

__version__ = "0.3.0"

__all__ = ["__version__"]

#: Gymnasium id -> built-in world (each also as ``<id>-Goal-v0`` with its goal and
#: ``<id>-Subtask-v0``; see :mod:`moprl.world.env`).
GYMNASIUM_IDS = {"moprl/FourRooms-v0": "four-rooms", "moprl/NineRooms-v0": "nine-rooms",
                 "moprl/LShape-v0": "l-shape"}

#: The goal label of each world's ``-Goal-v0`` id (``moprl.world.env.GOALS``).
_GOALS = {"four-rooms": "g", "nine-rooms": "g", "l-shape": "home"}


def _register() -> None:
    """Register the built-in worlds with Gymnasium (idempotent; the env modules load
    only when an env is made)."""
    import gymnasium

    for env_id, name in GYMNASIUM_IDS.items():
        base = env_id.removesuffix("-v0")
        specs = {
            env_id: ("moprl.world.env:GridWorldEnv", {"world": name}),
            f"{base}-Goal-v0": ("moprl.world.env:GridWorldEnv",
                                {"world": name, "goal": _GOALS[name]}),
        }
        for spec_id, (entry, kwargs) in specs.items():
            if spec_id not in gymnasium.registry:
                gymnasium.register(spec_id, entry_point=entry, kwargs=kwargs,
                                   vector_entry_point="moprl.world.vector:GridWorldVectorEnv")
        if f"{base}-Subtask-v0" not in gymnasium.registry:
            gymnasium.register(f"{base}-Subtask-v0",
                               entry_point="moprl.subtasks.env:make_subtask_env",
                               kwargs={"world": name})


_register()
