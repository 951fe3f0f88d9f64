"""The settings of plane growing, validated once (issue 14: options objects).

One frozen :class:`GrowthOptions` serves both modes of section 9 (grouping tentative matches
into planes, :func:`explorer.planar.growing.group_planes`; matching detected keypoints plane
by plane, :func:`explorer.planar.growing.match_planes`); :func:`explorer.grow_planes` keeps
the keyword arguments as the convenient front door and builds one from them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from explorer import _validate as v
from explorer.options import merged, replaced
from explorer.planar.growth_energy import LABEL_COST

GROUPINGS = ("greedy", "energy")


@dataclass(frozen=True)
class GrowthOptions:
    """Settings of :func:`explorer.grow_planes` shared by its two modes; a wrong value raises
    ValueError naming the field when the object is made.

    Attributes
    ----------
    grouping : "energy" (default: robust re-growth, a proposal pool, planes chosen by a
        global energy) or "greedy" (section 9 as written); grouping mode only.
    label_cost : the cost of a plane in the energy, in matches' worth of an outlier's cost.
    epipolar : the energy's rounds of 3-match proposals under the first two planes' epipole.
    sigma : pixel noise (std) of every coordinate; None marginalises it in the energy
        grouping (1 px elsewhere).
    confidence : of the Mahalanobis gate (chi-square, 2 dof), in (0, 1).
    min_support : matches a hypothesis needs to become a plane ("greedy", matching mode).
    max_planes : the most planes found.
    hypotheses : tries per plane, or the most a round of "energy" grows.
    max_passes : prediction passes per hypothesis.
    ambiguity : matching mode: the nearest candidate must be below this fraction of the
        second's distance, in (0, 1).
    record : keep the rejected candidates of every pass in the events (the app's display).

    Examples
    --------
    >>> from explorer.planar.growth_options import GrowthOptions
    >>> GrowthOptions(hypotheses=50).replace(max_planes=3).max_planes
    3
    >>> GrowthOptions(confidence=1.5)
    Traceback (most recent call last):
    ...
    ValueError: confidence must be a number strictly between 0 and 1, got 1.5
    """

    grouping: str = "energy"
    label_cost: float = LABEL_COST
    epipolar: bool = False
    sigma: float | None = None
    confidence: float = 0.99
    min_support: int = 20
    max_planes: int = 8
    hypotheses: int = 100
    max_passes: int = 20
    ambiguity: float = 0.25
    record: bool = False

    def __post_init__(self):
        v.choice(self.grouping, "grouping", GROUPINGS)
        v.positive(self.label_cost, "label_cost")
        if self.sigma is not None:
            v.positive(self.sigma, "sigma")
        v.probability(self.confidence, "confidence")
        for name in ("min_support", "max_planes", "hypotheses", "max_passes"):
            v.positive(getattr(self, name), name, integer=True)
        v.probability(self.ambiguity, "ambiguity")

    def replace(self, **changes) -> GrowthOptions:
        """A copy with ``changes`` (validated); ValueError naming an unknown setting."""
        return replaced(self, changes)

    @classmethod
    def merged(cls, options: GrowthOptions | None, settings: dict) -> GrowthOptions:
        """``options`` (default: the defaults) with the keyword ``settings`` that differ from
        the defaults; ValueError when a setting is given both ways, differently."""
        return merged(cls, options, settings)


FIELDS = tuple(f.name for f in dataclasses.fields(GrowthOptions))
