"""The settings of a reconstruction, validated once (issue 14: options objects).

:func:`explorer.pipeline.reconstruct_pair` and :func:`explorer.pipeline.reconstruct_matches`
take one :class:`ReconstructionOptions` (``options=``) or, as the convenient front door,
the same settings as keywords.
"""

from __future__ import annotations

from dataclasses import dataclass

from explorer import _validate as v
from explorer.options import merged, replaced
from explorer.planar.growth_options import GrowthOptions
from explorer.reconstruction.triangulation import TRIANGULATION_METHODS


@dataclass(frozen=True)
class ReconstructionOptions:
    """Settings of a reconstruction; a wrong value raises ValueError naming the field.

    Attributes
    ----------
    triangulation : one of ``TRIANGULATION_METHODS`` (Zhang's appendix A.3; default
        "optimal", Hartley & Sturm's correction then linear triangulation).
    planes : grow planes on the inliers (section 9) and fit a patch to each (True), or not.
    plane_options : the :class:`~explorer.planar.growth_options.GrowthOptions` they are grown
        with (default: grow_planes' defaults, the noise marginalised).
    metric : a metric frame where the pair has intrinsics (reconstruct_pair), else projective.

    Examples
    --------
    >>> from explorer.pipeline_options import ReconstructionOptions
    >>> ReconstructionOptions(triangulation="linear_eigen").replace(planes=False).planes
    False
    """

    triangulation: str = "optimal"
    planes: bool = True
    plane_options: GrowthOptions = GrowthOptions()
    metric: bool = True

    def __post_init__(self):
        v.choice(self.triangulation, "triangulation", TRIANGULATION_METHODS)
        for name in ("planes", "metric"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")
        if not isinstance(self.plane_options, GrowthOptions):
            raise ValueError(f"plane_options: a GrowthOptions expected, got {type(self.plane_options).__name__}")

    def replace(self, **changes) -> ReconstructionOptions:
        """A copy with ``changes`` (validated); ValueError naming an unknown setting."""
        return replaced(self, changes)

    @classmethod
    def merged(cls, options, settings: dict) -> ReconstructionOptions:
        """``options`` with the keyword ``settings`` that differ from the defaults (see
        :func:`explorer.options.merged`)."""
        return merged(cls, options, settings)
