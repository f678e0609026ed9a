"""The one-sample fast path (``observe_one``, its compiled kernel) gives what the vectorised
``observe`` gives, on every kind of model, and leaves every sample it cannot answer to
``observe``: until its model is prepared, and for good when the kernel cannot load; the
service's answers to small batches (fast path) and large ones (vectorised) are the same
messages, their numbers equal to rounding (1e-12)."""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import threading
import time
import warnings

import numpy as np
import pytest
from message_helpers import assert_same_answer, measurement
from test_observer_runtime import inputs_at
from test_observer_synthetic import identified_model, make_truth

import services.observer
import services.observer.single as single
from services.observer.model import ObserverModel
from services.observer.model_file import DEFAULT_MODEL_PATH, load_model
from services.observer.presets import PRESETS
from services.observer.runtime import observe
from services.observer.service import SINGLE_MAX, ObserverCore, Received
from services.observer.single import observe_one, prepare
from services.transport.publish import encode

AIRSPEEDS_KN = np.linspace(10.0, 140.0, 300)  # below, between and beyond every model's nodes


def _heteroscedastic(model: ObserverModel, seed: int = 3) -> ObserverModel:
    """``model`` with a sigma model that depends on the regressors (random coefficients)."""
    rng = np.random.default_rng(seed)
    return dataclasses.replace(
        model,
        sigma_model="heteroscedastic",
        sigma_offset=rng.normal(0.0, 0.3, model.sigma_offset.shape),
        sigma_weights=rng.uniform(0.0, 0.2, model.sigma_weights.shape),
        sigma_scale=np.abs(rng.normal(1e-3, 2e-4, model.sigma_scale.shape)),
    )


def _models() -> dict[str, ObserverModel]:
    three = identified_model(make_truth(nodes_kn=(30.0, 50.0, 70.0)))
    return {
        "shipped": load_model(DEFAULT_MODEL_PATH),
        "paper augmented": load_model(PRESETS["paper-augmented"].model_path),
        "three nodes": three,
        "no beta": identified_model(outputs=("alpha_tpp_rad", "c_t")),
        "one node": identified_model(make_truth(nodes_kn=(50.0,)), band_kn=5.0),
        "heteroscedastic": _heteroscedastic(three),
    }


MODELS = _models()


@pytest.fixture(autouse=True, scope="module")
def _prepared() -> None:
    """The compiled kernel loaded for every model of this module (as the service does it, in
    the background, at start)."""
    assert prepare(MODELS.values())
    assert single.kernel_state() == "compiled"


BUS = {"n_x": 0.0, "n_y": 0.0, "n_z": 1.0, "theta0_rad": 0.16, "theta1s_rad": -0.03, "theta1c_rad": 0.01}
BUS |= {"phi_rad": 0.0, "theta_rad": 0.0, "p_rad_s": 0.0, "q_rad_s": 0.0, "r_rad_s": 0.0}
BUS |= {"vertical_speed_m_s": 0.0}
"""Data-bus values of a level flight, for models that read the bus (the shipped default)."""


def _inputs(model: ObserverModel, airspeed_kn: np.ndarray) -> dict[str, np.ndarray]:
    """Measurements at the airspeeds, with the data bus (plus a little noise) when the model reads it."""
    cols = inputs_at(model, airspeed_kn)
    rng = np.random.default_rng(11)
    for name in model.required_inputs:
        if name not in cols:
            cols[name] = BUS[name] + 0.005 * rng.standard_normal(airspeed_kn.size)
    return cols


@pytest.mark.parametrize("name", list(MODELS))
def test_one_sample_at_a_time_gives_what_observe_gives(name: str) -> None:
    model = MODELS[name]
    cols = _inputs(model, AIRSPEEDS_KN)
    est = observe(model, cols)
    flags = est.flag_tuples()
    seen_flags = set()
    for i in range(AIRSPEEDS_KN.size):
        one = observe_one(model, {key: float(column[i]) for key, column in cols.items()})
        assert one is not None, f"sample {i} was left to observe"
        assert list(one.values) == list(est.values) and list(one.sigma) == list(est.sigma)
        for key in est.values:
            # 300 samples take observe's grouped path (matrix products): an output near zero
            # (beta of a level flight) is the difference of larger terms, so rounding is
            # relative to those terms (about 1e-16 of them), hence the absolute floor.
            np.testing.assert_allclose(one.values[key], est.values[key][i], rtol=1e-12, atol=1e-15)
            np.testing.assert_allclose(one.sigma[key], est.sigma[key][i], rtol=1e-12, atol=0)
        assert one.flags == flags[i]
        seen_flags.add(one.flags)
    assert ("extrapolated",) in seen_flags or ("extrapolated", "off_envelope") in seen_flags


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("a0_rad", float("nan")),
        ("a0_rad", None),  # what the service's optional fields are when left out
        ("rho_kg_m3", 0.0),
        ("weight_n", -1.0),
        ("airspeed_m_s", -3.0),
        ("a1s_rad", float("inf")),
    ],
)
def test_an_invalid_input_is_left_to_observe(field: str, value: float | None) -> None:
    model = MODELS["shipped"]
    sample = {key: float(column[0]) for key, column in _inputs(model, np.array([60.0])).items()}
    assert observe_one(model, sample) is not None
    sample[field] = value
    assert observe_one(model, sample) is None
    est = observe(model, {key: np.array([v], dtype=np.float64) for key, v in sample.items()})
    assert est.invalid_input[0]  # what observe says of it


def test_a_model_reading_no_density_or_weight_answers_a_hover_sample() -> None:
    """Only density and weight must be positive: without them nothing is checked but the
    airspeed's sign, so a hover sample (airspeed 0) is answered, as observe answers it."""
    model = identified_model(make_truth(measurements=("a0_rad", "a1s_rad", "b1s_rad", "theta_tr_rad")))
    assert prepare([model])
    cols = _inputs(model, np.array([0.0]))
    one = observe_one(model, {key: float(column[0]) for key, column in cols.items()})
    assert one is not None
    est = observe(model, cols)
    assert not est.invalid_input[0]
    for key, value in one.values.items():
        assert value == pytest.approx(est.values[key][0], rel=1e-12, abs=1e-15), key


@pytest.mark.parametrize("value", [1.7e308, -1e200])
def test_an_absurd_magnitude_is_left_to_observe_without_a_warning(value: float) -> None:
    """Finite but far outside any range (the service's ranges switched off): the product could
    overflow, so the sample goes to observe, which answers it under np.errstate."""
    model = MODELS["shipped"]
    sample = {key: float(column[0]) for key, column in _inputs(model, np.array([60.0])).items()}
    sample["a0_rad"] = value
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert observe_one(model, sample) is None


def _answers(core: ObserverCore, items: list[Received]) -> list[tuple[str | None, bytes]]:
    return [(answer.key, answer.payload) for answer in core.process(items)]


def test_the_service_answers_small_and_large_batches_with_the_same_bytes() -> None:
    """Batches of SINGLE_MAX samples take the fast path, one batch of them all the vectorised
    path: the answers are the same bytes, a malformed payload among them included (its Error)."""
    model = MODELS["shipped"]
    payloads = []
    for seq, airspeed_m_s in enumerate(np.linspace(5.0, 75.0, 4 * SINGLE_MAX)):
        update = {"airspeed_m_s": airspeed_m_s, **BUS}
        payloads.append(encode(measurement(seq, "sim1").model_copy(update=update)))
    payloads[5] = b'{"not": "a measurement"}'
    items = [Received("rotorstate/sim1/measurements", p, len(p), time.monotonic_ns()) for p in payloads]
    small_core = ObserverCore(model, "observer", clock=lambda: 1.0)
    small = [
        a for i in range(0, len(items), SINGLE_MAX) for a in _answers(small_core, items[i : i + SINGLE_MAX])
    ]
    large = _answers(ObserverCore(model, "observer", clock=lambda: 1.0), items)
    assert [k for k, _ in small] == [k for k, _ in large]
    for (_, a), (_, b) in zip(small, large, strict=True):
        assert_same_answer(a, b)
    kinds = [key.rsplit("/", 1)[1] for key, _ in small if key is not None]
    assert kinds.count("estimates") == len(items) - 1 and kinds.count("errors") == 1
    flags = {tuple(json.loads(p)["flags"]) for key, p in small if key.endswith("estimates")}
    assert ("extrapolated",) in flags or ("extrapolated", "off_envelope") in flags


def test_a_model_not_prepared_is_left_to_observe_until_its_background_preparation_ends() -> None:
    """A model the service has not prepared (another airframe's, loaded later): its first
    samples give None (observe answers them) and start its preparation in the background;
    then it answers, with what observe gives."""
    model = dataclasses.replace(MODELS["three nodes"])  # a new model object: not prepared
    sample = {key: float(column[0]) for key, column in _inputs(model, np.array([45.0])).items()}
    assert observe_one(model, sample) is None
    deadline = time.monotonic() + 60.0
    while (one := observe_one(model, sample)) is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert one is not None
    expected = observe_one(MODELS["three nodes"], sample)
    assert expected is not None and one == expected


def test_a_kernel_that_cannot_load_leaves_every_sample_to_observe(monkeypatch: pytest.MonkeyPatch) -> None:
    """numba missing or broken: prepare says so once (state, log) and never retries; every
    sample goes to observe, and the service still answers it."""
    monkeypatch.setattr(single, "_kernel", None)
    monkeypatch.setattr(single, "_state", "not loaded")
    monkeypatch.setitem(sys.modules, "services.observer.compiled", None)  # the import fails
    monkeypatch.delattr(services.observer, "compiled", raising=False)
    model = dataclasses.replace(MODELS["shipped"])
    assert not prepare([model])
    assert single.kernel_state().startswith("unavailable: ModuleNotFoundError")
    sample = {key: float(column[0]) for key, column in _inputs(model, np.array([60.0])).items()}
    assert observe_one(model, sample) is None
    single.prepare_in_background([model])  # no retry: nothing pending, no thread
    assert not single._pending
    payload = encode(measurement(0, "sim1").model_copy(update={"airspeed_m_s": 30.0, **BUS}))
    answer = ObserverCore(model).process([Received("rotorstate/sim1/measurements", payload, len(payload), 0)])
    assert answer[0].error is None and answer[0].key == "rotorstate/sim1/estimates"


def test_every_derived_regressor_has_a_compiled_formula_that_agrees() -> None:
    """The kernel's derived regressors (compiled.derived) are model.py's, on ordinary and edge
    values (hover, a climb steeper than the airspeed, no density, NaN): a derived regressor
    added to one table and not the other fails here."""
    from services.observer.compiled import DERIVED_KINDS, derived
    from services.observer.model import DERIVED_MEASUREMENTS

    assert set(DERIVED_KINDS) == set(DERIVED_MEASUREMENTS)
    rng = np.random.default_rng(5)
    edges = [0.0, -0.5, 1.2, 0.5, 60.0, -80.0, float("nan")]
    for name, (sources, formula) in DERIVED_MEASUREMENTS.items():
        for _ in range(200):
            values = [
                float(rng.choice(edges)) if rng.random() < 0.3 else float(rng.normal(5, 20)) for _ in sources
            ]
            expected = float(formula(dict(zip(sources, values, strict=True))))
            padded = [*values, 0.0, 0.0][:3]
            got = derived(DERIVED_KINDS[name], *padded)
            if math.isnan(expected):
                assert math.isnan(got), (name, values)
            else:
                assert got == pytest.approx(expected, rel=1e-14, abs=1e-300), (name, values)


def test_the_numpy_backend_answers_every_sample_with_observe(monkeypatch: pytest.MonkeyPatch) -> None:
    """ROTORSTATE_OBSERVER_BACKEND=numpy: no kernel (nothing imported, state "off"), every
    sample left to observe, no background preparation started."""
    monkeypatch.setattr(single, "_kernel", None)
    monkeypatch.setattr(single, "_state", "not loaded")
    monkeypatch.setenv(single.BACKEND_ENV, "numpy")
    model = dataclasses.replace(MODELS["shipped"])
    assert not prepare([model])
    assert single.kernel_state() == "off"
    sample = {key: float(column[0]) for key, column in _inputs(model, np.array([60.0])).items()}
    assert observe_one(model, sample) is None
    assert not single._pending


def test_observe_one_never_waits_for_a_preparation_under_way() -> None:
    """While the kernel loads (the preparation holds its lock for about a second), the worker's
    observe_one of a model not prepared yet returns None at once (observe answers) instead of
    waiting for the lock; the model is prepared once the lock is free."""
    model = dataclasses.replace(MODELS["three nodes"])
    sample = {key: float(column[0]) for key, column in _inputs(model, np.array([45.0])).items()}
    answers: list[object] = []
    with single._lock:  # a preparation under way
        worker = threading.Thread(target=lambda: answers.append(observe_one(model, sample)))
        worker.start()
        worker.join(timeout=30.0)
        assert not worker.is_alive(), "observe_one waited for the preparation's lock"
    assert answers == [None]
    deadline = time.monotonic() + 60.0
    while observe_one(model, sample) is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert observe_one(model, sample) is not None
