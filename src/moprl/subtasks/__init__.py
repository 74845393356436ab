"""Subtasks: ``start -> goal`` inside an operation area, their files and generation."""

from moprl.subtasks.spec import (
    BUILTIN_SETS,
    Area,
    Subtask,
    SubtaskError,
    builtin_set,
    dumps_subtasks,
    generate,
    load_subtasks,
    loads_subtasks,
    subtasks_from_records,
    validate,
    waypoints,
)

__all__ = [
    "BUILTIN_SETS",
    "Area",
    "Subtask",
    "SubtaskError",
    "builtin_set",
    "dumps_subtasks",
    "generate",
    "load_subtasks",
    "loads_subtasks",
    "subtasks_from_records",
    "validate",
    "waypoints",
]
