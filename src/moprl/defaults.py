"""Every default the method and its experiments share, in one place: the thesis's
budgets, episode counts and caps, and its task lists (docs/thesis.md).

Nothing here imports anything; the command line, the learners, the controller and
``moprl reproduce`` read these names instead of repeating the numbers.
"""

from __future__ import annotations

#: Evaluation episodes per subtask and controller episodes per path (the thesis:
#: 600, which with Hoeffding's eps = :data:`HOEFFDING_EPS` gives confidence 0.90).
EPISODES = 600
#: Hoeffding's eps for the reported success (the thesis: 0.05).
HOEFFDING_EPS = 0.05
#: Step cap of a whole controller episode (the thesis: 300).
CONTROLLER_STEPS = 300
#: Step cap of a subtask episode in training and estimation (the thesis: 100).
SUBTASK_STEPS = 100
#: Largest subtask MDP (agent cells x obstacle placements) solved exactly.
MAX_STATES = 3_000_000
#: Episodes per execution mode on which greedy vs sampled is chosen for a subtask
#: (kept apart from the estimate's episodes).
PICK_EPISODES = 300
#: The thesis's per-subtask training budgets (environment steps) by world name.
THESIS_STEPS = {"four-rooms": 5_000, "nine-rooms": 40_000}
#: The per-subtask budget of any other world.
DEFAULT_STEPS = 10_000
#: Training steps per task and method in the comparison with the baselines (the
#: thesis: 100,000; MOPRL splits them over its subtasks).
TASK_STEPS = 100_000
#: Seeds the thesis averages over.
THESIS_SEEDS = 3
#: The thesis's five four-room tasks (its Table A.1, in that order).
FOUR_ROOM_TASKS = ("F g | F p", "F (g & F p)", "F g", "F g & G !r3",
                   "F (g & F (p & F (g & F start)))")
#: The thesis's three nine-room tasks (its Tables 5.3-5.5).
NINE_ROOM_TASKS = ("F g | F y", "(!R4 U p) & (!R7 U g)", "F y & F c & F p & F g")

#: The learner of each learner preset (``PpoConfig.preset``), here so that the command
#: line knows whether its workers need torch before it imports the learner settings.
PRESET_LEARNERS = {"default": "numpy", "thesis": "sb3"}

#: Wall times on 2 cores, as ``--help``, the README and the docs state them (a test
#: keeps the three in step). Measured on the 2-core CI-class machine, 2026-12-15:
#: ``moprl demo`` 36-38 s with a fresh cache and 10-11 s reusing its run;
#: ``moprl reproduce --quick`` 891 s (14 min 52 s wall); the pair measurement of the
#: four-room set about 10 s; the full reproduction (three seeds) about 2.5 hours: the
#: comparison 2,665 s and the nine-room section 166 s (2026-12-22, the numpy learner),
#: the learning curves 6,617 s (2026-12-19, other work on the machine).
TIME_ESTIMATES = {
    "demo": "about 40 s",
    "demo_reused": "about 10 s",
    "pairs": "about 10 s",
    "quick": "about 15 minutes",
    "full": "about 2.5 hours",
}
