"""Domains: the environments the method works in, behind one interface.

:mod:`moprl.domains.base` defines the interface (:class:`Domain`,
:class:`Episodes`, :class:`SubtaskSpec`); :mod:`moprl.domains.grid` is the grid
worlds' implementation, :mod:`moprl.domains.gym` the adapter for any Gymnasium
environment. ``docs/domains.md`` explains how to write one.
"""

from moprl.domains.base import (
    Capabilities,
    Domain,
    DomainError,
    Episodes,
    Letter,
    SubtaskSpec,
    capabilities,
)

__all__ = ["Capabilities", "Domain", "DomainError", "Episodes", "Letter", "SubtaskSpec",
           "capabilities"]
