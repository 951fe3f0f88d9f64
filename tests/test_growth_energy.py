"""grow_planes(grouping="energy"): robust re-growth, the proposal pool chosen by a global
energy, noise-only re-assignment and the rejection of ill-conditioned states (issue 12)."""

import numpy as np
import pytest

import explorer
from explorer.matching.evaluate import misclassification
from explorer.planar.growth_energy import energy, icm, minimise, neighbour_graph
from explorer.planar.growth_events import replay
from explorer.planar.growth_frames import Frames
from explorer.planar.growth_pool import well_conditioned
from explorer.planar.growth_regrow import robust_state
from explorer.planar.growth_store import MatchStore

K = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])
IDENTITY = np.array([1.0, 0, 0, 0, 1.0, 0, 0, 0])  # the state a of A = I


def _plane_points(rng, n, normal, d, box, R, t):
    x = np.c_[rng.uniform(box[0], box[1], n), rng.uniform(box[2], box[3], n)]
    r = np.c_[x, np.ones(n)] @ np.linalg.inv(K).T
    X = r * (d / (r @ normal))[:, None]
    q = (X @ R.T + t) @ K.T
    return x, q[:, :2] / q[:, 2:]


def multi_plane_scene(rng, sizes=(300, 100, 10), tilt=20.0, outlier_fraction=0.5, noise=0.5):
    """x1, x2 (N, 2) pixels and labels (N,) (0 outlier): a fronto-parallel plane at 4 m over
    x in [60, 320], the next plane adjacent to it along x = 320 at ``tilt`` degrees, a small
    patch in a corner; ``noise`` px on every coordinate, then the outliers: half of them
    uniform in both images, half local mismatches (a feature near a plane's match in image 1
    matched 5-30 px away from its true position in image 2, as repeated texture does)."""
    c, s = np.cos(0.05), np.sin(0.05)
    R, t = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]), np.array([-1.0, 0.05, 0.05])
    seam = 4.0 * np.linalg.inv(K) @ np.array([320.0, 240, 1])
    n2 = np.array([np.sin(np.radians(tilt)), 0, np.cos(np.radians(tilt))])
    planes = [
        (np.array([0, 0, 1.0]), 4.0, (60, 320, 60, 420)),
        (n2, n2 @ seam, (320, 580, 60, 420)),
        (np.array([1.0, 0, 0.2]) / np.hypot(1, 0.2), 1.5, (20, 60, 20, 60)),
    ]
    parts = [_plane_points(rng, m, *planes[k], R, t) for k, m in enumerate(sizes)]
    x1, x2 = np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])
    labels = np.concatenate([np.full(m, k + 1) for k, m in enumerate(sizes)])
    x1, x2 = x1 + rng.normal(0, noise, x1.shape), x2 + rng.normal(0, noise, x2.shape)
    n_out = int(round(len(x1) * outlier_fraction / (1 - outlier_fraction)))
    far = [np.c_[rng.uniform(0, 640, n_out - n_out // 2), rng.uniform(0, 480, n_out - n_out // 2)] for _ in range(2)]
    src = rng.integers(0, len(x1), n_out // 2)
    off = rng.uniform(5, 30, (len(src), 2)) * rng.choice([-1, 1], (len(src), 2))
    o1, o2 = np.r_[far[0], x1[src] + rng.normal(0, 3, (len(src), 2))], np.r_[far[1], x2[src] + off]
    return np.r_[x1, o1], np.r_[x2, o2], np.r_[labels, np.zeros(n_out, int)]


@pytest.fixture(scope="module")
def scene():
    return multi_plane_scene(np.random.default_rng(0))


@pytest.fixture(scope="module")
def energy_run(scene):
    x1, x2, _ = scene
    return explorer.grow_planes(x1, x2, sigma=0.5, grouping="energy", rng=0, record=True)


@pytest.mark.slow
def test_the_energy_separates_adjacent_planes_that_greedy_extraction_merges(scene, energy_run):
    x1, x2, truth = scene
    greedy = explorer.grow_planes(x1, x2, sigma=0.5, grouping="greedy", rng=0)
    assert len(energy_run.planes) == 2  # the 10-match patch cannot pay a label cost of 10
    assert misclassification(energy_run.labels, truth) < 0.1
    assert misclassification(energy_run.labels, truth) < misclassification(greedy.labels, truth) - 0.03
    for pl in energy_run.planes:  # each plane is one true plane
        lab = truth[pl.members]
        assert np.mean(lab == np.bincount(lab).argmax()) > 0.9


@pytest.mark.slow
def test_the_label_cost_is_the_model_selection(scene):
    x1, x2, truth = scene
    g = explorer.grow_planes(x1, x2, sigma=0.5, grouping="energy", rng=0, label_cost=150.0)
    assert len(g.planes) == 1  # only the 300-match plane saves more than 150 matches' cost
    assert np.mean(truth[g.planes[0].members] == 1) > 0.9
    none = explorer.grow_planes(x1, x2, sigma=0.5, grouping="energy", rng=0, label_cost=1000.0, hypotheses=10)
    assert len(none.planes) == 0 and not none.labels.any()


def _hypotheses_reaching_a_plane(x1, x2, truth, regrow, n=100):
    """Of ``n`` hypotheses drawn as the run draws them (a random match and 3 of its 6 nearest,
    grown over every match), how many end with 20 matches of one true plane making 90 % of
    their support, with or without the robust re-growth."""
    from explorer.kalman.batch_filter import chi2_quantile
    from explorer.planar.growth_hypothesis import GrowthRun, try_hypothesis
    from explorer.progress import Control

    st = MatchStore(Frames(x1, x2, 0.5), x1, x2)
    run = GrowthRun(chi2_quantile(0.99, 2), 4, 8, 1, 20, 0.25, False, np.random.default_rng(7), Control(), [])
    run.regrow, good = regrow, 0
    for h in range(n):
        out = try_hypothesis(st, np.arange(len(st)), run, h, 1)
        if out is not None:
            lab = truth[out[2]]
            top = np.bincount(lab[lab > 0], minlength=2).max()
            good += top >= 20 and top >= 0.9 * len(lab)
    return good


@pytest.mark.slow
def test_the_robust_regrowth_takes_hypotheses_to_a_plane_that_the_plain_growth_loses(scene):
    """The issue's finding 1: the first passes accept local mismatches under the seed's wide
    covariance, the update leaves the plane and the verification drops the true matches too."""
    plain = _hypotheses_reaching_a_plane(*scene, regrow=False)
    robust = _hypotheses_reaching_a_plane(*scene, regrow=True)
    assert robust >= plain + 5 and robust >= 2 * plain


def test_robust_state_recovers_the_plane_of_an_accepted_set_with_gross_mismatches(scene):
    x1, x2, truth = scene
    rng = np.random.default_rng(1)
    on = np.flatnonzero(truth == 1)[:40]
    off = np.flatnonzero(truth == 0)[:15]  # 27 % gross mismatches among the accepted
    st = MatchStore(Frames(x1, x2, 0.5), x1, x2)
    accepted = np.r_[on, off]
    gate = explorer.planar.growing.chi2_quantile(0.99, 2)
    a, P, inl = robust_state(st, accepted, gate, rng)
    assert set(inl.tolist()) >= set(on[st.noise_distances(st.refit(a, on)[0], on) < gate].tolist())
    assert not set(inl.tolist()) & set(off.tolist())
    plain, _ = st.refit(IDENTITY, accepted)  # least squares on all
    assert np.count_nonzero(st.noise_distances(plain, on) < gate) < 0.5 * len(on)


def test_an_ill_conditioned_state_is_rejected(scene):
    x1, x2, truth = scene
    st = MatchStore(Frames(x1, x2, 0.5), x1, x2)
    on = np.flatnonzero(truth == 1)
    _, P = st.refit(IDENTITY, on)
    assert well_conditioned(P)[0]
    line = np.c_[np.linspace(100, 500, 35), np.full(35, 200.0)] + np.random.default_rng(2).normal(0, 1e-3, (35, 2))
    rnd = np.random.default_rng(3).uniform(0, 480, (35, 2))  # 35 outliers on a line of image 1
    stl = MatchStore(Frames(line, rnd, 0.5), line, rnd)
    _, Pl = stl.refit(IDENTITY, np.arange(35))
    ok, cond = well_conditioned(Pl)
    assert not ok and cond > 1e9


def test_every_new_kind_is_an_event_and_the_history_replays(energy_run):
    g = energy_run
    kinds = {ev.kind for ev in g.events}
    assert {"regrow", "assignment", "refit", "plane"} <= kinds
    assert np.array_equal(g.replay(len(g.events))["labels"], g.labels)
    k = next(i for i, ev in enumerate(g.events) if ev.kind == "assignment")
    ev = g.events[k]
    assert np.array_equal(g.replay(k + 1)["labels"], ev.data["labels"])
    assert ev.data["energy"] == pytest.approx(ev.data["data"] + ev.data["smoothness"] + ev.data["label_cost"])
    regrow = next(ev for ev in g.events if ev.kind == "regrow")
    assert regrow.data["inliers"] <= regrow.data["accepted"]


@pytest.mark.slow
def test_a_degenerate_proposal_is_recorded():
    p = explorer.load_pair("elderhalla")
    g = explorer.grow_planes(p.x1, p.x2, grouping="energy", rng=0)
    bad = [ev for ev in g.events if ev.kind == "degenerate"]
    assert bad and all(ev.data["condition"] >= 1 / np.sqrt(np.finfo(float).eps) for ev in bad)
    planes = {ev.plane for ev in g.events if ev.kind == "plane"}
    assert planes == {pl.label for pl in g.planes}
    assert replay([*bad, *g.events[-1:]], len(g.labels))["hypothesis"] is None


def test_icm_never_raises_the_energy_and_removal_drops_a_useless_plane():
    rng = np.random.default_rng(4)
    pos = rng.uniform(0, 100, (200, 2))
    graph = neighbour_graph(pos)
    D = np.ones((3, 200))
    D[0, pos[:, 0] < 50] = 0.1
    D[1, pos[:, 0] >= 50] = 0.1
    D[2, :3] = 0.0  # explains three matches: not worth a label cost of 10
    start = rng.integers(0, 4, 200)
    C = np.c_[np.ones(200), D.T]
    lab = icm(start, C, graph, 0.2)
    assert energy(lab, C, graph, 0.2, 10)[0] <= energy(start, C, graph, 0.2, 10)[0]
    chosen, labels, _ = minimise(D, graph, 0.2, 10.0, 8, chosen=[0, 1, 2])
    assert sorted(chosen) == [0, 1]
    assert np.all(labels[pos[:, 0] < 50] == chosen.index(0) + 1)
