"""Options objects (issue 14): frozen dataclasses of settings, validated once when made, that
the keyword arguments of a front-door call are folded into. Kept here once for every options
class (:class:`explorer.planar.growth_options.GrowthOptions`,
:class:`explorer.pipeline_options.ReconstructionOptions`)."""

from __future__ import annotations

import dataclasses


def replaced(options, changes: dict):
    """A copy of the frozen dataclass ``options`` with ``changes`` (validated by its
    ``__post_init__``); ValueError naming a setting it does not have."""
    names = [f.name for f in dataclasses.fields(options)]
    unknown = sorted(set(changes) - set(names))
    if unknown:
        raise ValueError(f"{unknown[0]}: not a setting of {type(options).__name__} ({', '.join(names)})")
    return dataclasses.replace(options, **changes)


def merged(cls, options, settings: dict, name: str = "options"):
    """``options`` (an instance of ``cls``; None: the keyword ``settings`` alone) with the
    keyword ``settings`` that differ from ``cls``'s defaults; ValueError when a setting is
    given both ways, differently, or when ``options`` is not a ``cls``."""
    keywords = cls(**settings)  # validated
    if options is None:
        return keywords
    if not isinstance(options, cls):
        raise ValueError(f"{name}: a {cls.__name__} expected, got {type(options).__name__}")
    default = cls()
    given = [k for k in settings if getattr(keywords, k) != getattr(default, k)]
    clash = [k for k in given if getattr(keywords, k) != getattr(options, k)]
    if clash:
        raise ValueError(f"{clash[0]}: given both in {name} and as a keyword, differently")
    return options
