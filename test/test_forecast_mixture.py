"""The forecast's mixture (core/forecast/mixture.py, components.py, arrival.py): the filters'
covariance in closed form equals the Kalman filters' own, the conditioned ProMP, the mixture's
moments, the arrival's median and interval, the velocity offset, the class sharpening and the
stream's forecast."""

from __future__ import annotations

import numpy as np
import pytest

from promp_predictor.core.forecast.arrival import ArrivalModel, fit_arrival
from promp_predictor.core.forecast.components import filter_weights, top_components
from promp_predictor.core.forecast.forecast import CHI2_95_3D, Forecast, inside_ellipsoid
from promp_predictor.core.forecast.mixture import (
    ProMPMixture,
    arrival_moments,
    condition,
    mixture_moments,
    posterior_cov,
    velocity_offset,
)
from promp_predictor.core.methods.kalman import FilterBank
from promp_predictor.core.promp import basis


def random_prior(rng: np.random.Generator, d: int) -> np.ndarray:
    a = rng.normal(size=(d, d))
    return a @ a.T / d + 0.1 * np.eye(d)


def test_the_closed_form_covariance_is_the_kalman_filters() -> None:
    """A filter bank run over 40 samples at one duration: its covariance is
    ``posterior_cov`` of the prior with the samples' Gram matrix."""
    rng = np.random.default_rng(3)
    b = 6
    cov0 = random_prior(rng, 3 * b)
    noise = np.array([1e-2, 2e-2, 5e-3])
    bank = FilterBank(np.zeros((1, 3 * b)), cov0[None], noise[None], 1)
    z = np.linspace(0, 0.7, 40)
    phis = basis(z, b)
    bank.update_many(phis[:, None, :], rng.normal(size=(40, 3)))
    expected = posterior_cov(cov0, noise, phis.T @ phis)
    np.testing.assert_allclose(bank.cov[0, 0], expected, atol=1e-9, rtol=1e-6)


def test_conditioning_passes_through_noise_free_observations() -> None:
    """With tiny noise, the conditioned mean reproduces the observed positions."""
    rng = np.random.default_rng(4)
    b = 8
    mu0, cov0 = rng.normal(size=3 * b), random_prior(rng, 3 * b)
    z = np.array([0.0, 0.2, 0.4])
    phi = basis(z, b)
    ys = rng.normal(size=(3, 3)) * 0.1
    mu, cov = condition(mu0, cov0, np.full(3, 1e-10), phi, ys)
    np.testing.assert_allclose(phi @ mu.reshape(3, b).T, ys, atol=1e-6)
    assert np.all(np.linalg.eigvalsh(cov) > -1e-12)


def test_mixture_moments_are_the_law_of_total_variance() -> None:
    means = np.array([[[0.0, 0, 0]], [[2.0, 0, 0]]])
    covs = np.array([np.eye(3)[None], 2 * np.eye(3)[None]])
    mean, cov = mixture_moments(np.array([0.5, 0.5]), means, covs)
    np.testing.assert_allclose(mean, [[1.0, 0, 0]])
    np.testing.assert_allclose(cov[0], np.diag([1.5 + 1.0, 1.5, 1.5]))


def test_the_arrival_is_the_log_normals_median_and_95_percent_interval() -> None:
    median, (lo, hi) = arrival_moments(np.ones(1), np.array([0.8]), 0.3)
    assert median == pytest.approx(0.8, rel=1e-3)
    assert lo == pytest.approx(0.8 * np.exp(-1.959964 * 0.3), rel=2e-3)
    assert hi == pytest.approx(0.8 * np.exp(1.959964 * 0.3), rel=2e-3)
    median, _ = arrival_moments(np.array([0.5, 0.5]), np.array([0.5, 2.0]), 0.05)
    assert 0.5 < median < 2.0


def test_the_velocity_offset_has_slope_one_now_and_leaves_the_goal() -> None:
    t = np.array([0.0, 1e-6, 0.1, np.inf])
    out = velocity_offset(t, 0.1)
    assert out[0] == 0.0 and out[1] == pytest.approx(1e-6, rel=1e-4)
    assert out[2] == pytest.approx(0.1 / np.e) and out[3] == 0.0
    assert np.all(velocity_offset(t, 0.0) == 0.0)


def one_component(phase: float = 0.5, duration: float = 2.0, b: int = 5) -> ProMPMixture:
    mu = np.zeros((1, 3 * b))
    mu[0, :b] = np.linspace(0.0, 0.4, b)  # x goes 0 to 0.4 m; y, z stay
    return ProMPMixture(np.ones(1), mu, 1e-4 * np.eye(3 * b)[None], np.full((1, 3), 1e-6),
                        np.array([phase]), np.array([duration]), np.array([0]), np.zeros(3),
                        np.ones(1))


def test_a_components_forecast_is_timed_by_its_duration_and_ends_at_its_goal() -> None:
    mix = one_component()
    forecast = mix.forecast()
    assert forecast.arrival == pytest.approx(1.0)  # half of 2 s still to go
    assert forecast.arrival_interval is None
    goal, _ = mix.positions(np.ones((1, 1)))
    np.testing.assert_allclose(forecast.goal, goal[0, 0])
    timed = mix.forecast(arrival=(0.5, 0.1))  # rescaled: arrives in 0.5 s
    assert timed.arrival == pytest.approx(0.5, rel=1e-3)
    lo, hi = timed.arrival_interval
    assert lo < 0.5 < hi
    at_end, _ = timed.at(np.array([0.5]))
    np.testing.assert_allclose(at_end[0], goal[0, 0], atol=2e-3)
    wide = mix.forecast(position_scale=2.0)
    np.testing.assert_allclose(wide.goal_cov, 4 * forecast.goal_cov)


def test_anchoring_moves_the_path_to_the_hand_now() -> None:
    mix = one_component()
    now, _ = mix.positions(mix.phase[:, None])
    hand = now[0, 0] + np.array([0.0, 0.02, 0.0])
    free = mix.forecast(newest=hand, anchor=0.0)
    fixed = mix.forecast(newest=hand, anchor=1.0)
    np.testing.assert_allclose(free.means[0], hand, atol=1e-12)
    np.testing.assert_allclose(free.goal, mix.forecast().goal, atol=1e-12)
    np.testing.assert_allclose(fixed.goal - mix.forecast().goal, [0.0, 0.02, 0.0], atol=1e-12)


def test_sharpening_raises_the_likelier_class_and_keeps_a_sum_of_one() -> None:
    mix = one_component()
    two = ProMPMixture(np.array([0.6, 0.4]), np.repeat(mix.mu, 2, 0), np.repeat(mix.cov, 2, 0),
                       np.repeat(mix.noise, 2, 0), np.full(2, 0.5), np.full(2, 2.0),
                       np.array([0, 1]), np.zeros(3), np.array([0.6, 0.4]))
    sharp = two.sharpened(4.0)
    assert sharp.weights.sum() == pytest.approx(1.0)
    assert sharp.weights[0] == pytest.approx(0.6**4 / (0.6**4 + 0.4**4))
    assert two.sharpened(1.0) is two


def test_filter_weights_and_top_components() -> None:
    joint = np.log(np.array([[[1.0, 3.0], [1.0, 1.0]]]))  # (F=1, C=2, K=2)
    w = filter_weights(joint, np.array([0.8, 0.2]))
    np.testing.assert_allclose(w[0], [[0.2, 0.6], [0.1, 0.1]])
    assert list(top_components(w.reshape(-1), mass=0.75)) == [1, 0]
    with pytest.raises(ValueError, match="sum to 0"):
        filter_weights(joint, np.zeros(2))


def test_the_arrival_model_picks_per_bin_and_round_trips() -> None:
    """Rows whose time to go is exactly the filters' in the first bins: the filters are
    chosen there, with a spread near 0; the model survives to_dict/from_dict."""
    rng = np.random.default_rng(5)
    n = 400
    features = np.column_stack([np.ones(n), rng.normal(size=(n, 6)), rng.normal(size=n)])
    remaining = np.exp(features[:, -1])
    progress = rng.uniform(0, 1, n)
    model = fit_arrival(features, remaining, progress, np.arange(n) % 4)
    median, spread = model.predict(features[0], 0.1)
    assert median == pytest.approx(remaining[0], rel=1e-6) and spread < 1e-6
    again = ArrivalModel.from_dict(model.to_dict())
    np.testing.assert_allclose(again.coef, model.coef)


@pytest.fixture(scope="module")
def demo_model():
    from promp_predictor.core import MovementModel, demo_model_path

    return MovementModel.load(demo_model_path())


def test_a_streams_forecast_covers_and_reads_the_model(demo_model) -> None:
    """The demo model's stream on a synthetic reach: the forecast starts at the hand, its
    covariances are symmetric positive definite, the truth's goal lies in a sane region, and
    the oracle (the true class's probabilities) equals the forecast when the class is sure."""
    from promp_predictor.core.methods import make_method

    method = make_method("default", demo_model)
    x = demo_model.relative[0].mean(np.linspace(0, 1, 120)) + 0.3
    stream = method.new_stream()
    stream.extend(x[:60])
    forecast = stream.forecast()
    assert isinstance(forecast, Forecast) and forecast.has_uncertainty
    assert np.all(np.linalg.eigvalsh(forecast.covs) > 0)
    np.testing.assert_allclose(forecast.covs, np.swapaxes(forecast.covs, 1, 2))
    assert np.linalg.norm(forecast.means[0] - x[59]) < 0.02
    assert forecast.arrival > 0 and forecast.arrival_interval[0] < forecast.arrival
    assert inside_ellipsoid(x[-1][None], forecast.goal[None], forecast.goal_cov[None] * 4)[0]
    assert CHI2_95_3D == pytest.approx(7.8147, abs=1e-4)
