"""The motion of the found planes (Faugeras & Lustman, sections 4-6): each plane's eight
candidates (R, t/d, n) and their pruning, and the motion the two largest planes agree on."""

from __future__ import annotations

from explorer.reconstruction.cameras import normalized_coordinates


def decompose(planes, K1, K2, pts1, pts2):
    """Give each plane (in place) its ``decomposition`` and ``pruning`` from intrinsics
    K1, K2 (3, 3) and its matches pts1[k], pts2[k] ((n_k, 2) pixels)."""
    from explorer.planar.decomposition import decompose_pixel_homography, prune

    for pl, (x1, x2) in zip(planes, zip(pts1, pts2, strict=True), strict=True):
        dec = decompose_pixel_homography(pl.H, K1, K2)
        if not dec:
            continue
        n1, n2 = normalized_coordinates(K1, x1), normalized_coordinates(K2, x2)
        pl.decomposition, pl.pruning = dec, prune(dec, n1, n2)


def common_motion(planes):
    """Section 6: the motion chosen by the two largest planes' Proposition-4 survivors
    (their common (R, t direction)), or None."""
    from explorer.planar.disambiguation import by_second_plane

    with_pruning = sorted((p for p in planes if p.pruning is not None), key=lambda p: -len(p.members))
    if len(with_pruning) < 2:
        return None
    a, b = with_pruning[:2]
    choice = by_second_plane(a.pruning.after_proposition4, b.pruning.after_proposition4)
    return {"planes": (a.label, b.label), "choice": choice} if choice and choice.consistent else None
