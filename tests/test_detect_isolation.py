"""Isolation by significance: the evidence against a dense computation, the link sets of contacts whose
torque is J^T F, the noise level against a loop, the detector file and the event format."""

from __future__ import annotations

import numpy as np
import pytest

from arcollide.detect import DetectorConfig, load_detector, write_detector
from arcollide.detect import isolation as iso
from arcollide.errors import DetectError
from arcollide.robot.dynamics import point_jacobian


@pytest.fixture(scope="module")
def points(ar10):
    return iso.ContactPoints.of(ar10)


def _dense_log_evidence(y, q, noise, model, points, relative_error):
    """The same evidence the plain way: the n x n covariance s^2 J^T J + D, its determinant and solve."""
    var = noise**2 + (relative_error * y) ** 2
    out = []
    for k, pts in enumerate(points.points):
        ll = []
        for p in pts:
            a = point_jacobian(model, q, k, p).T
            for s in iso.FORCE_SCALES_N:
                cov = s**2 * a @ a.T + np.diag(var)
                _, logdet = np.linalg.slogdet(cov)
                ll.append(-0.5 * (y @ np.linalg.solve(cov, y) + logdet + y.size * np.log(2 * np.pi)))
        ll = np.array(ll)
        out.append(ll.max() + np.log(np.mean(np.exp(ll - ll.max()))))
    return np.array(out)


@pytest.mark.parametrize("name", ["ar10", "ur5e"])  # a DH table and a URDF (joint axes off the frames' z)
def test_evidence_matches_the_dense_computation(name, request):
    model = request.getfixturevalue(name)
    points = iso.ContactPoints.of(model)
    rng = np.random.default_rng(0)
    q = rng.uniform(-1.5, 1.5, model.n)
    noise = np.array([0.3, 0.8, 0.35, 0.05, 0.03, 0.03])
    y = point_jacobian(model, q, 3, points.points[3][7]).T @ np.array([20.0, -35.0, 10.0]) + rng.normal(0, noise)
    got = iso.link_log_evidence(y, q, noise, model, points)
    want = _dense_log_evidence(y, q, noise, model, points, iso.RELATIVE_ERROR)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-6)


def _surface_point(model, link, rng):
    from arcollide.sim.virtual import contact_point, link_segments

    return contact_point(link_segments(model)[link], rng)


@pytest.mark.parametrize("link", range(6))
def test_strong_contacts_are_isolated_to_a_set_holding_their_link(ar10, points, link):
    """Contacts J^T F of 100 N with the noise of a real arm's residual: the true link is in the set, no
    link below the highest joint that moved is, and the most distal link of the set is the event's link."""
    rng = np.random.default_rng(10 + link)
    noise = np.array([0.3, 0.8, 0.35, 0.05, 0.03, 0.03])
    hits = single = 0
    for _ in range(12):
        q = rng.uniform(-2.0, 2.0, ar10.n)
        x = _surface_point(ar10, link, rng)
        direction = rng.normal(size=3)
        tau = point_jacobian(ar10, q, link, x).T @ (100.0 * direction / np.linalg.norm(direction))
        y = tau + rng.normal(0.0, noise)
        links, prob = iso.credible_links(iso.link_log_evidence(y, q, noise, ar10, points))
        assert prob.sum() == pytest.approx(1.0) and links == sorted(links)
        hits += link in links
        single += len(links) == 1
        moved = np.flatnonzero(np.abs(y) / noise > 8.0)
        if moved.size:  # a joint that clearly moved rules out every link before it
            assert min(links) >= moved[-1]
    assert hits >= 11
    if link == 5:  # the last joint's torque tells the last link from the wrist on most directions
        assert single >= 6


def test_without_a_significant_joint_the_data_cannot_tell(ar10, points):
    noise = np.full(ar10.n, 1.0)
    links, prob = iso.credible_links(iso.link_log_evidence(np.zeros(ar10.n), np.zeros(ar10.n), noise, ar10, points))
    assert len(links) > 1


def test_residual_change_noise_matches_a_loop():
    rng = np.random.default_rng(4)
    t = np.cumsum(rng.uniform(0.0008, 0.0012, 4000))
    r = np.cumsum(rng.normal(size=(t.size, 2)), axis=0)
    quiet = rng.random(t.size) > 0.2
    sum_sq, count = iso.residual_change_noise(t, r, quiet, horizon_s=0.05, filter_s=0.0)
    want_sq, want_n = np.zeros(2), 0
    for i in range(t.size):
        j = i + 1
        while j < t.size and t[j] < t[i] + 0.05:
            j += 1
        if j < t.size and quiet[i] and quiet[j]:
            want_sq += (r[j] - r[i]) ** 2
            want_n += 1
    assert count == want_n
    np.testing.assert_allclose(sum_sq, want_sq, rtol=1e-12)


def test_isolation_table_round_trip_and_validation(tmp_path):
    cfg = DetectorConfig(kind="residual", thresholds={"residual": 5.0}, isolation_noise={"j1": 0.5, "j2": 0.1},
                         isolation_horizon_s=0.2, isolation_level=0.9)
    path = write_detector(tmp_path / "d.toml", cfg)
    back = load_detector(path)
    assert (back.isolation_noise, back.isolation_horizon_s, back.isolation_level) == ({"j1": 0.5, "j2": 0.1}, 0.2, 0.9)
    assert "[isolation]" in path.read_text()
    plain = write_detector(tmp_path / "p.toml", DetectorConfig(kind="residual", thresholds={"residual": 5.0}))
    assert "isolation]" not in plain.read_text()  # without noise levels the file is as before the table
    for text, needle in (("noise = { j1 = -1.0 }", "[isolation] noise.j1 must be positive"),
                         ("noise = 0.3\nlevel = 1.5", "[isolation] level must be at most 1")):
        bad = tmp_path / "bad.toml"
        bad.write_text(f'[detector]\nkind = "residual"\n[thresholds]\nresidual = 1.0\n[isolation]\n{text}\n')
        with pytest.raises(DetectError, match=needle.replace("[", r"\[").replace("]", r"\]")):
            load_detector(bad)


def test_events_carry_the_link_set_and_each_joints_significance(ar10):
    """A step of external torque J^T F on link 4 in an otherwise quiet residual: detect's events say so."""
    from arcollide.detect.pipeline import Signals, detect_events

    n = 3000
    t = np.arange(n) * 1e-3
    q = np.tile(np.array([0.3, -0.8, 1.1, 0.4, 0.9, -0.2]), (n, 1))
    rng = np.random.default_rng(5)
    noise = np.array([0.3, 0.8, 0.35, 0.05, 0.03, 0.03])
    point = iso.ContactPoints.of(ar10).points[4][12]  # on the surface, 5 cm off the wrist axis
    jac = point_jacobian(ar10, q[0], 4, point)
    force = 40.0 * jac[:, 4] / np.linalg.norm(jac[:, 4]) + np.array([0.0, 0.0, 20.0])  # turns the wrist joint
    tau = jac.T @ force
    residual = rng.normal(0.0, 0.2, (n, 6)) * noise
    residual[1500:] += tau * (1 - np.exp(-25.0 * (t[1500:] - t[1500])))[:, None]
    names = tuple(ar10.joint_names)
    thr = np.abs(tau) / 2 + 10 * noise
    cfg = DetectorConfig(kind="residual", thresholds={"residual": dict(zip(names, thr))},
                         isolation_noise=dict(zip(names, noise)))
    signals = Signals(t, residual, None, None, np.zeros(n, bool), {"residual": thr}, names, q=q, model=ar10)
    (event,) = detect_events(signals, cfg)
    assert 4 in event["links"] and event["link"] == max(event["links"])
    assert set(event["significance"]) == set(names)
    assert event["significance"]["joint_5"] > 10 and event["significance"]["joint_6"] < 5
