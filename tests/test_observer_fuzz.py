"""Property-based fuzzing of the observer's input validation (hypothesis).

In process: :func:`validate_measurement` never raises and returns either a Measurement or a
rejection whose kind is one of the documented payload kinds, for random bytes, random JSON
values and mutated valid measurements; a valid measurement passes. Through the live service (a
smaller run): every fuzzed payload is answered by exactly the Estimate or Error that the
in-process validation predicts, in order, and the service keeps running.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from services.contract.messages import (
    ESTIMATE_FLAGS,
    MAX_JSON_INTEGER,
    MEASUREMENT_FIELDS,
    MEASUREMENT_REQUIRED_FIELDS,
    Error,
    Estimate,
    EstimateSigma,
    Measurement,
)
from services.observer.model_file import load_model
from services.observer.runtime import ESTIMATE_VALUE_NAMES
from services.observer.service import estimate_json
from services.observer.validation import (
    PAYLOAD_ERROR_KINDS,
    Rejection,
    _check_ranges,
    _check_required,
    _passes,
    limits_for_model,
    validate_measurement,
)
from services.transport.config import free_tcp_port, loopback_endpoint, session_config
from services.transport.heartbeat import wait_for_status
from services.transport.process import ProcessGroup, wait_until
from services.transport.publish import encode
from services.transport.session import open_session

GOLDEN_MODEL = Path(__file__).parent / "data" / "golden" / "model.json"

VALID = {
    "schema": "rotorstate.Measurement",
    "schema_version": 1,
    "vehicle": "fuzz",
    "seq": 7,
    "t_s": 1.5,
    "a0_rad": 0.07,
    "a1s_rad": 0.01,
    "b1s_rad": -0.004,
    "rho_kg_m3": 1.2,
    "weight_n": 85000.0,
    "theta_tr_rad": 0.12,
    "airspeed_m_s": 30.0,
    "altitude_m": 300.0,
    "oat_k": 286.0,
}
"""A valid measurement inside every default range and the golden model's weight range."""

FIELDS = list(VALID)

json_scalars = (
    st.none()
    | st.booleans()
    | st.integers(min_value=-(2**70), max_value=2**70)
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=20)
)
json_values = st.recursive(
    json_scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)
raw_tokens = st.sampled_from(
    ["NaN", "Infinity", "-Infinity", "1e999", "-1e999", "", "nul", "0x10", "+1", "01"]
)


@st.composite
def mutated_measurements(draw: st.DrawFn) -> bytes:
    """A valid measurement with a few fields replaced, dropped, added or written as raw tokens."""
    document: dict[str, Any] = dict(VALID)
    raw: dict[str, str] = {}
    for _ in range(draw(st.integers(min_value=1, max_value=3))):
        field = draw(st.sampled_from([*FIELDS, "extra"]))
        action = draw(st.sampled_from(["value", "drop", "raw", "scale"]))
        if action == "drop":
            document.pop(field, None)
        elif action == "raw":
            document[field] = f"@@{field}@@"
            raw[f'"@@{field}@@"'] = draw(raw_tokens)
        elif action == "scale" and isinstance(document.get(field), float):
            document[field] = document[field] * draw(st.sampled_from([-1.0, 0.0, 10.0, 1e6, 1e-9]))
        else:
            document[field] = draw(json_values)
    text = json.dumps(document)
    for placeholder, token in raw.items():
        text = text.replace(placeholder, token)
    if draw(st.booleans()):
        cut = draw(st.integers(min_value=0, max_value=len(text)))
        text = text[:cut] if draw(st.booleans()) else text
    return text.encode("utf-8", "surrogatepass")


payloads = (
    st.binary(max_size=300)
    | json_values.map(lambda v: json.dumps(v).encode())
    | mutated_measurements()
    | st.text(max_size=200).map(lambda t: t.encode("utf-8", "surrogatepass"))
)


def check_verdict(result: Measurement | Rejection) -> None:
    """The validation contract: a valid Measurement, or a documented rejection."""
    if isinstance(result, Rejection):
        assert result.kind in PAYLOAD_ERROR_KINDS, result
        assert result.detail
        assert result.seq is None or (isinstance(result.seq, int) and result.seq >= 0)
    else:
        assert isinstance(result, Measurement)
        assert result.vehicle == "fuzz"
        values = [getattr(result, name) for name in MEASUREMENT_FIELDS]
        assert all(v is None or math.isfinite(v) for v in values)
        assert all(getattr(result, name) is not None for name in MEASUREMENT_REQUIRED_FIELDS)


def test_an_optional_field_the_model_needs_is_answered_invalid_input_naming_it() -> None:
    """A model that uses a data-bus field (n_z) cannot answer a measurement without it."""
    limits = replace(limits_for_model(load_model(GOLDEN_MODEL)), required=("n_z",))
    result = validate_measurement(json.dumps(VALID).encode(), "fuzz", limits)
    assert isinstance(result, Rejection)
    assert (result.kind, result.field, result.seq) == ("invalid_input", "n_z", 7)
    assert "'n_z' is absent or null" in result.detail
    assert isinstance(
        validate_measurement(json.dumps({**VALID, "n_z": 1.01}).encode(), "fuzz", limits), Measurement
    )
    assert isinstance(
        validate_measurement(json.dumps({**VALID, "n_z": None}).encode(), "fuzz", limits), Rejection
    )


field_values = (
    st.none()
    | st.floats()  # NaN and infinities included
    | st.sampled_from([0.0, -0.0, 1e-9, 1e6])
)


@given(
    st.dictionaries(st.sampled_from(list(MEASUREMENT_FIELDS)), field_values, max_size=6),
    st.sampled_from([0, 7, 2**53 - 1, 2**53, 2**64]),
)
@settings(max_examples=300, deadline=None)
def test_the_fast_range_check_agrees_with_the_field_by_field_checks(
    update: dict[str, float | None], seq: int
) -> None:
    """``_passes`` (C calls) says True exactly when the field-by-field checks find nothing and
    every ranged field is measured; False sends the sample to those checks, which then decide."""
    limits = limits_for_model(load_model(GOLDEN_MODEL))
    limits = replace(limits, required=("altitude_m",))  # a required optional field too
    fields = {name: VALID.get(name) for name in MEASUREMENT_FIELDS} | update
    m = Measurement.model_construct(**{"vehicle": "fuzz", "seq": seq, "t_s": 0.0, **fields})
    slow = _check_ranges(m, limits) or _check_required(m, limits)
    all_measured = all(m.__dict__[name] is not None for name in limits.ranges)
    assert _passes(m, limits) == (slow is None and all_measured)


def test_the_valid_template_is_accepted() -> None:
    result = validate_measurement(
        json.dumps(VALID).encode(), "fuzz", limits_for_model(load_model(GOLDEN_MODEL))
    )
    assert isinstance(result, Measurement)


@settings(max_examples=400, deadline=None)
@given(payloads)
def test_validation_never_raises_and_answers_with_a_documented_kind(payload: bytes) -> None:
    check_verdict(validate_measurement(payload, "fuzz"))


@settings(max_examples=200, deadline=None)
@given(mutated_measurements())
def test_mutated_measurements_are_accepted_only_when_they_still_validate(payload: bytes) -> None:
    result = validate_measurement(payload, "fuzz")
    check_verdict(result)
    if isinstance(result, Measurement):  # then it is a Measurement by the contract itself
        assert Measurement.model_validate_json(payload) == result


@settings(max_examples=200, deadline=None)
@given(
    st.sampled_from(FIELDS[5:]), raw_tokens.filter(lambda t: t in {"NaN", "Infinity", "-Infinity", "1e999"})
)
def test_non_finite_tokens_are_named(field: str, token: str) -> None:
    text = json.dumps({**VALID, field: "@@"}).replace('"@@"', token)
    result = validate_measurement(text.encode(), "fuzz")
    assert isinstance(result, Rejection) and result.kind == "non_finite"
    assert result.field == field and result.seq == 7


finite = st.floats(allow_nan=False, allow_infinity=False)
spread = st.floats(min_value=0.0, allow_infinity=False)


@settings(max_examples=300, deadline=None)
@given(
    vehicle=st.from_regex(r"[A-Za-z0-9_-]{1,64}", fullmatch=True),
    seq=st.integers(min_value=0, max_value=MAX_JSON_INTEGER),
    t_s=finite,
    values=st.fixed_dictionaries({name: finite for name in ESTIMATE_VALUE_NAMES}),
    sigma=st.fixed_dictionaries({name: spread for name in ESTIMATE_VALUE_NAMES}),
    no_beta=st.booleans(),
    flags=st.lists(st.sampled_from(ESTIMATE_FLAGS), unique=True),
)
def test_the_fast_estimate_encoder_writes_what_the_contract_model_writes(
    vehicle: str, seq: int, t_s: float, values: dict, sigma: dict, no_beta: bool, flags: list[str]
) -> None:
    if no_beta:
        values["beta_rad"] = sigma["beta_rad"] = None
    fast = estimate_json(vehicle, seq, t_s, values, sigma, flags, "augmented-0123456789ab")
    model = Estimate(
        vehicle=vehicle,
        seq=seq,
        t_s=t_s,
        **values,
        sigma=EstimateSigma(**sigma),
        flags=flags,
        model="augmented-0123456789ab",
    )
    assert json.loads(fast) == json.loads(encode(model))
    assert Estimate.model_validate_json(fast) == model


# --------------------------------------------------------------------------
# Through the live service


@pytest.fixture(scope="module")
def live_observer(tmp_path_factory: pytest.TempPathFactory):
    """A hub session (test side) and an observer process connected to it."""
    endpoint = loopback_endpoint(free_tcp_port())
    logs = tmp_path_factory.mktemp("fuzz-logs")
    answers: list[tuple[str, bytes]] = []
    with (
        open_session(session_config("peer", listen=[endpoint]), handle_signals=False) as hub,
        ProcessGroup(logs) as group,
    ):
        for key in ("rotorstate/*/estimates", "rotorstate/*/errors"):
            hub.session.declare_subscriber(
                key, lambda s: answers.append((str(s.key_expr), s.payload.to_bytes()))
            )
        group.spawn(
            "observer",
            ["observer", "--model", str(GOLDEN_MODEL), "--name", "obs-fuzz", "--connect", endpoint],
        )
        status = wait_for_status(hub.session, "rotorstate/obs-fuzz/status", timeout_s=60)
        assert status is not None, group.log("observer")
        yield hub, answers, group


_round = iter(range(10**6))


@pytest.mark.slow
@settings(
    max_examples=10,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(st.lists(payloads, min_size=10, max_size=30))
def test_the_live_service_answers_every_fuzzed_payload_as_validation_predicts(live_observer, batch) -> None:
    hub, answers, group = live_observer
    vehicle = f"fuzz{next(_round)}"
    key = f"rotorstate/{vehicle}/measurements"
    limits = limits_for_model(load_model(GOLDEN_MODEL))
    expected = []
    for payload in batch:
        # the template's vehicle is "fuzz": rename it so that valid samples match their key
        payload = payload.replace(b'"fuzz"', f'"{vehicle}"'.encode())
        verdict = validate_measurement(payload, vehicle, limits)
        expected.append(
            ("estimate", verdict.seq) if isinstance(verdict, Measurement) else ("error", verdict.kind)
        )
        hub.session.put(key, payload)
    sentinel = json.dumps({**VALID, "vehicle": vehicle, "seq": 999_999}).encode()
    hub.session.put(key, sentinel)
    expected.append(("estimate", 999_999))

    def mine() -> list[tuple[str, bytes]]:
        return [(k, p) for k, p in list(answers) if k.split("/")[1] == vehicle]

    assert wait_until(lambda: len(mine()) >= len(expected), 60), group.log("observer")[-2000:]
    got_estimates = [Estimate.model_validate_json(p).seq for k, p in mine() if k.endswith("/estimates")]
    got_errors = [Error.model_validate_json(p).error for k, p in mine() if k.endswith("/errors")]
    assert got_estimates == [v for kind, v in expected if kind == "estimate"]
    assert got_errors == [v for kind, v in expected if kind == "error"]
    assert group.processes["observer"].poll() is None
