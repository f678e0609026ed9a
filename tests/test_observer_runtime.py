"""Runtime observer: s = T(mu) m + q(mu) with T, q linear in mu between nodes, clamped and
flagged outside, eq. 6 for alpha_fus, sigmas from the residual covariance, invalid inputs."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from test_observer_synthetic import (
    SHAFT_TILT_FWD_RAD,
    TIP_SPEED_M_S,
    identified_model,
    make_truth,
    sample_measurements,
)

from services.observer import runtime
from services.observer.model import DERIVED_MEASUREMENTS, KNOT_M_S, ObserverModel, derive_measurement
from services.observer.runtime import observe


def inputs_at(model: ObserverModel, airspeed_kn: np.ndarray, seed: int = 5) -> dict[str, np.ndarray]:
    v = np.asarray(airspeed_kn, dtype=np.float64) * KNOT_M_S
    return sample_measurements(v.size, np.random.default_rng(seed), v)


def node_prediction(model: ObserverModel, k: int, cols: dict[str, np.ndarray]) -> np.ndarray:
    X = np.column_stack([cols[m] for m in model.measurements])
    return X @ model.T[k].T + model.q[k]


def stacked(est: runtime.Estimates, model: ObserverModel) -> np.ndarray:
    return np.column_stack([est.values[o] for o in model.outputs])


@pytest.fixture(scope="module")
def model() -> ObserverModel:
    return identified_model(make_truth(nodes_kn=(30.0, 50.0, 70.0)))


def test_at_a_node_the_estimate_is_that_node_map(model: ObserverModel) -> None:
    for k, v_kn in enumerate((30.0, 50.0, 70.0)):
        cols = inputs_at(model, np.full(20, v_kn))
        est = observe(model, cols)
        np.testing.assert_allclose(
            stacked(est, model), node_prediction(model, k, cols), rtol=1e-12, atol=1e-15
        )
        assert not est.extrapolated.any() and not est.invalid_input.any()


def test_between_nodes_coefficients_are_linear_in_mu(model: ObserverModel) -> None:
    v_kn = np.linspace(30.0, 70.0, 41)
    cols = inputs_at(model, v_kn)
    est = observe(model, cols)
    mu = v_kn * KNOT_M_S / TIP_SPEED_M_S
    lo = np.where(v_kn < 50.0, 0, 1)
    w = (mu - model.node_mu[lo]) / (model.node_mu[lo + 1] - model.node_mu[lo])
    expected = np.empty((v_kn.size, 3))
    for k in (0, 1):
        rows = lo == k
        sub = {n: c[rows] for n, c in cols.items()}
        a, b = node_prediction(model, k, sub), node_prediction(model, k + 1, sub)
        expected[rows] = (1 - w[rows, None]) * a + w[rows, None] * b
    np.testing.assert_allclose(stacked(est, model), expected, rtol=1e-11, atol=1e-14)
    midway = v_kn == 40.0
    np.testing.assert_allclose(
        stacked(est, model)[midway],
        0.5 * (node_prediction(model, 0, cols) + node_prediction(model, 1, cols))[midway],
        rtol=1e-11,
    )
    assert not est.extrapolated.any()


def test_outside_the_nodes_coefficients_are_clamped_and_flagged(model: ObserverModel) -> None:
    v_kn = np.array([0.0, 10.0, 29.9, 30.0, 70.0, 70.1, 140.0])
    cols = inputs_at(model, v_kn)
    est = observe(model, cols)
    np.testing.assert_array_equal(est.extrapolated, [True, True, True, False, False, True, True])
    below, above = v_kn < 30.0, v_kn > 70.0
    np.testing.assert_allclose(stacked(est, model)[below], node_prediction(model, 0, cols)[below], rtol=1e-12)
    np.testing.assert_allclose(stacked(est, model)[above], node_prediction(model, 2, cols)[above], rtol=1e-12)
    assert est.flags(0) == ["extrapolated"] and est.flags(3) == []


def test_mu_hat_is_airspeed_over_tip_speed(model: ObserverModel) -> None:
    cols = inputs_at(model, np.array([0.0, 45.0, 120.0]))
    est = observe(model, cols)
    np.testing.assert_allclose(est.mu_hat, cols["airspeed_m_s"] / TIP_SPEED_M_S, rtol=1e-15)
    assert est.values["mu"] is est.mu_hat


def test_alpha_fus_follows_paper_eq_6(model: ObserverModel) -> None:
    cols = inputs_at(model, np.linspace(20.0, 80.0, 30))
    est = observe(model, cols)
    expected = est.values["alpha_tpp_rad"] + SHAFT_TILT_FWD_RAD - cols["a1s_rad"]
    np.testing.assert_allclose(est.values["alpha_fus_rad"], expected, rtol=1e-15, atol=1e-17)
    np.testing.assert_array_equal(est.sigma["alpha_fus_rad"], est.sigma["alpha_tpp_rad"])


def test_sigma_is_the_root_of_the_interpolated_residual_variance() -> None:
    base = identified_model(make_truth(nodes_kn=(30.0, 50.0, 70.0)))
    cov = np.zeros_like(base.residual_cov)
    for k, var in enumerate((1e-6, 4e-6, 9e-6)):
        cov[k] = np.diag([var, var * 1e-4, 4 * var])
    fits = tuple(dataclasses.replace(f, mu_hat_error_rms=0.001 * (k + 1)) for k, f in enumerate(base.fits))
    model = dataclasses.replace(base, residual_cov=cov, fits=fits)
    est = observe(model, inputs_at(model, np.array([30.0, 40.0, 70.0, 100.0])))
    np.testing.assert_allclose(est.sigma["alpha_tpp_rad"], np.sqrt([1e-6, 2.5e-6, 9e-6, 9e-6]), rtol=1e-12)
    np.testing.assert_allclose(est.sigma["beta_rad"], 2 * np.sqrt([1e-6, 2.5e-6, 9e-6, 9e-6]), rtol=1e-12)
    np.testing.assert_allclose(est.sigma["mu"], [0.001, 0.0015, 0.003, 0.003], rtol=1e-12)
    assert model.model_id != base.model_id


def test_non_finite_or_impossible_inputs_give_nan_and_the_invalid_flag(model: ObserverModel) -> None:
    cols = inputs_at(model, np.full(6, 45.0))
    cols["a0_rad"][1] = np.nan
    cols["theta_tr_rad"][2] = np.inf
    cols["airspeed_m_s"][3] = -1.0
    cols["rho_kg_m3"][4] = 0.0
    est = observe(model, cols)
    bad = np.array([False, True, True, True, True, False])
    np.testing.assert_array_equal(est.invalid_input, bad)
    for name, values in est.values.items():
        assert np.all(np.isnan(values[bad])), name
        assert np.all(np.isfinite(values[~bad])), name
        assert np.all(np.isnan(est.sigma[name][bad])), name
    assert not est.extrapolated[bad].any()
    assert est.flags(3) == ["invalid_input"]
    good = observe(model, {n: c[~bad] for n, c in cols.items()})
    np.testing.assert_allclose(stacked(est, model)[~bad], stacked(good, model), rtol=1e-15)


def test_vectorised_observe_equals_per_sample_calls(model: ObserverModel) -> None:
    cols = inputs_at(model, np.linspace(10.0, 90.0, 60))
    est = observe(model, cols)
    for i in range(60):
        one = observe(model, {n: c[i] for n, c in cols.items()})
        for name in est.values:
            np.testing.assert_allclose(one.values[name], est.values[name][i : i + 1], rtol=1e-13, atol=1e-16)
            np.testing.assert_allclose(one.sigma[name], est.sigma[name][i : i + 1], rtol=1e-13)
        assert one.flags(0) == est.flags(i)


@pytest.mark.parametrize("chunk", [97, 300])
def test_blocks_of_a_large_call_join_seamlessly(
    model: ObserverModel, monkeypatch: pytest.MonkeyPatch, chunk: int
) -> None:
    """Blocks of 97 take the few-sample path, blocks of 300 the grouped one, on other groups
    than the whole call: the same values to rounding (the matrix products' last digit depends
    on a sample's place in the product, so not bit for bit)."""
    cols = inputs_at(model, np.linspace(10.0, 90.0, 1001))
    whole = observe(model, cols)
    monkeypatch.setattr(runtime, "CHUNK_SAMPLES", chunk)
    blocks = observe(model, cols)
    for name in whole.values:
        np.testing.assert_allclose(whole.values[name], blocks.values[name], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(whole.sigma[name], blocks.sigma[name], rtol=1e-12)
    np.testing.assert_allclose(whole.envelope_d2, blocks.envelope_d2, rtol=1e-12)
    np.testing.assert_array_equal(whole.off_envelope, blocks.off_envelope)
    np.testing.assert_array_equal(whole.extrapolated, blocks.extrapolated)


def test_observe_is_stateless(model: ObserverModel) -> None:
    cols = inputs_at(model, np.linspace(10.0, 90.0, 50))
    first = observe(model, cols)
    observe(model, inputs_at(model, np.full(50, 55.0), seed=8))
    again = observe(model, cols)
    for name in first.values:
        np.testing.assert_array_equal(first.values[name], again.values[name])


def test_missing_or_misshapen_inputs_are_refused(model: ObserverModel) -> None:
    cols = inputs_at(model, np.full(5, 45.0))
    del cols["theta_tr_rad"]
    with pytest.raises(ValueError, match="lack theta_tr_rad"):
        observe(model, cols)
    cols = inputs_at(model, np.full(5, 45.0))
    cols["a0_rad"] = cols["a0_rad"][:3]
    with pytest.raises(ValueError, match="1-D arrays of one length"):
        observe(model, cols)


def test_a_model_without_beta_gives_no_beta() -> None:
    model = identified_model(outputs=("alpha_tpp_rad", "c_t"))
    est = observe(model, inputs_at(model, np.full(4, 50.0)))
    assert list(est.values) == ["alpha_tpp_rad", "c_t", "alpha_fus_rad", "mu"]
    assert "beta_rad" not in est.sigma


def test_a_single_node_model_is_constant_and_flags_outside_its_band() -> None:
    model = identified_model(make_truth(nodes_kn=(50.0,)), band_kn=5.0)
    v_kn = np.array([40.0, 45.0, 50.0, 55.0, 60.0])
    cols = inputs_at(model, v_kn)
    est = observe(model, cols)
    np.testing.assert_allclose(stacked(est, model), node_prediction(model, 0, cols), rtol=1e-12)
    np.testing.assert_array_equal(est.extrapolated, [True, False, False, False, True])


def test_empty_input_gives_empty_estimates(model: ObserverModel) -> None:
    est = observe(model, {n: np.empty(0) for n in model.required_inputs})
    assert len(est) == 0 and est.values["alpha_tpp_rad"].shape == (0,)


def test_the_flight_path_angle_comes_from_the_vertical_speed_and_the_airspeed() -> None:
    """gamma = asin(V_z / V) (Etkin and Reid 1996, 4.2): 3.2 m/s down at 30.9 m/s (60 kn) is a
    6 deg descent; at hover the airspeed floor of 1 m/s keeps it finite, and the ratio is
    clipped so a vertical speed above the airspeed gives +-90 deg, never NaN."""
    columns = {
        "vertical_speed_m_s": np.array([-30.87 * np.sin(np.radians(6.0)), 0.5, 3.0, -2.0]),
        "airspeed_m_s": np.array([30.87, 0.0, 2.0, 0.5]),
    }
    gamma = np.degrees(derive_measurement("flight_path_angle_rad", columns))
    np.testing.assert_allclose(gamma, [-6.0, 30.0, 90.0, -90.0], atol=1e-9)


def test_the_flight_path_angle_of_one_sample_in_floats_is_that_of_the_arrays() -> None:
    """The Python-float branch (the one-sample path) gives the array branch's values, the
    airspeed floor, the clipping and a NaN included."""
    vertical = [-3.2, 0.5, 3.0, -2.0, 0.0, math.nan, math.inf]
    airspeed = [30.87, 0.0, 2.0, 0.5, 40.0, 30.0, 30.0]
    columns = {"vertical_speed_m_s": np.array(vertical), "airspeed_m_s": np.array(airspeed)}
    arrays = derive_measurement("flight_path_angle_rad", columns)
    compute = DERIVED_MEASUREMENTS["flight_path_angle_rad"][1]
    pairs = zip(vertical, airspeed, strict=True)
    floats = [compute({"vertical_speed_m_s": v, "airspeed_m_s": a}) for v, a in pairs]
    assert all(isinstance(value, float) for value in floats)
    np.testing.assert_allclose(floats, arrays, rtol=1e-15, atol=0)
