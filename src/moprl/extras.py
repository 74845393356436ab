"""Optional dependencies ("extras") and the message a missing one gets.

moprl's core (worlds, tasks, subtasks, planning, guarantees) needs only numpy, scipy,
Gymnasium, rich and matplotlib. Learning and control need the ``learn`` extra (torch,
stable-baselines3, safetensors); a few switches need others. A command that needs an
extra that is not installed stops *before it writes anything* with
:class:`MissingExtra`, which names the extra and the command that installs it (the
command line prints it and exits 2), instead of failing with an ``ImportError``
halfway through.

The check only looks for the modules (:func:`importlib.util.find_spec`); it imports
nothing, so it costs microseconds.
"""

from __future__ import annotations

import importlib.util

from moprl.errors import MoprlError

__all__ = ["EXTRAS", "MissingExtra", "missing_modules", "require"]

#: extra name -> the top-level modules it provides (as imported, not as on PyPI).
EXTRAS: dict[str, tuple[str, ...]] = {
    "learn": ("torch", "stable_baselines3", "safetensors"),
    "ray": ("ray",),
    "spot": ("spot",),
    "tensorboard": ("tensorboard",),
    "examples": ("minigrid",),
    "docs": ("mkdocs", "mkdocstrings", "material"),
}

#: how to install an extra; torch first on CPU machines (see the README's Install).
_INSTALL = {
    "learn": 'pip install torch==2.13.0 && pip install "moprl[learn]" '
             "(torch first: an unpinned torch pulls a multi-GB CUDA build)",
}


class MissingExtra(MoprlError):
    """A feature needs an optional dependency that is not installed.

    :param extra: the extra to install (a key of :data:`EXTRAS`).
    :param needed_for: what needs it, e.g. ``"moprl train"``.
    :param modules: the modules that were not found.
    """

    def __init__(self, extra: str, needed_for: str, modules: tuple[str, ...]) -> None:
        self.extra = extra
        self.needed_for = needed_for
        self.modules = modules
        install = _INSTALL.get(extra, f'pip install "moprl[{extra}]"')
        super().__init__(
            f"{needed_for} needs the {extra!r} extra, which is not installed (missing: "
            f"{', '.join(modules)}); install it with: {install}")


def missing_modules(extra: str) -> tuple[str, ...]:
    """The modules of ``extra`` that cannot be imported here (empty when installed).

    :param extra: a key of :data:`EXTRAS`.
    :raises KeyError: for an unknown extra.
    """
    missing = []
    for module in EXTRAS[extra]:
        try:
            found = importlib.util.find_spec(module) is not None
        except (ImportError, ValueError):  # a broken or half-installed package
            found = False
        if not found:
            missing.append(module)
    return tuple(missing)


def require(extra: str, needed_for: str) -> None:
    """Raise :class:`MissingExtra` unless every module of ``extra`` is installed.

    :param extra: a key of :data:`EXTRAS`.
    :param needed_for: what needs it, for the message (``"moprl train"``,
        ``"--backend ray"``).
    """
    missing = missing_modules(extra)
    if missing:
        raise MissingExtra(extra, needed_for, missing)
