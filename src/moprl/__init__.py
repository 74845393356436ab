"""moprl: multi-objective planning over reinforcement-learned subtasks.

moprl implements MOPRL ("Combining Multi-Objective Planning with Reinforcement
Learning to Solve Complex Tasks in Environments with Sparse Rewards", master
thesis, 2023): learn one policy per subtask of a grid world with moving
obstacles, plan over the product of the subtask graph and the automaton of a
finite-trace LTL task for every Pareto-optimal (success probability, cost)
sequence of subtasks, and run the chosen sequence as a controller.

The top-level package imports nothing heavy; import the concept modules
(:mod:`moprl.world`, :mod:`moprl.tasks`, :mod:`moprl.planning`) directly.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
