"""Plausible wire messages for the transport, recorder and recovery tests, and the comparison of
two observer answers.

Values depend on ``seq`` so that every payload differs (byte-for-byte comparisons after a
recording or a recovery mean something) and a Truth matches the Measurement of its instant.
"""

from __future__ import annotations

import json

import pytest

from services.contract.messages import (
    TRUTH_CONTROL_FIELDS,
    TRUTH_STATE_FIELDS,
    Measurement,
    Truth,
    TruthControls,
    TruthState,
)

T0_NS = 1_700_000_000_000_000_000
"""An arbitrary Unix time [ns] for synthetic log times."""


def measurement(seq: int, vehicle: str = "heli1") -> Measurement:
    """A plausible Measurement whose values depend on seq (50 Hz)."""
    return Measurement(
        vehicle=vehicle,
        seq=seq,
        t_s=0.02 * seq,
        a0_rad=0.06 + 1e-5 * seq,
        a1s_rad=0.01 - 2e-6 * seq,
        b1s_rad=-0.002,
        rho_kg_m3=1.225,
        weight_n=88964.0,
        theta_tr_rad=0.12,
        airspeed_m_s=30.0 + 0.01 * seq,
        altitude_m=150.0,
        oat_k=288.15,
    )


def truth(seq: int, vehicle: str = "heli1") -> Truth:
    """A Truth of the same instant as :func:`measurement`."""
    return Truth(
        vehicle=vehicle,
        seq=seq,
        t_s=0.02 * seq,
        alpha_tpp_rad=-0.05 + 1e-5 * seq,
        c_t=0.0065,
        beta_rad=0.0,
        alpha_fus_rad=-0.03,
        mu=0.15,
        gamma_rad=-0.1,
        airspeed_m_s=30.0 + 0.01 * seq,
        thrust_n=90000.0,
        main_rotor_power_w=1.0e6,
        tail_rotor_thrust_n=4000.0,
        load_factor=1.0,
        state=TruthState(**{name: 0.001 * i + 1e-6 * seq for i, name in enumerate(TRUTH_STATE_FIELDS)}),
        controls=TruthControls(**{name: 0.1 + 0.01 * i for i, name in enumerate(TRUTH_CONTROL_FIELDS)}),
        segment="descent",
    )


def assert_same_answer(a: bytes, b: bytes) -> None:
    """Two observer answers are the same message: the same bytes but for the last digits of a
    value or a sigma (the one-sample path sums its products in numpy's order, ``observe`` in its
    own: 1e-12 relative, with a 1e-15 floor for an output near zero, such as a level flight's
    beta, that is the difference of larger terms)."""
    if a == b:
        return
    one, other = json.loads(a), json.loads(b)
    for numbers in (one, other):
        assert isinstance(numbers.get("sigma"), dict), f"not an Estimate: {numbers}"
    for mine, theirs in ((one, other), (one.pop("sigma"), other.pop("sigma"))):
        for key, value in list(mine.items()):
            if isinstance(value, float) and isinstance(theirs.get(key), float):
                assert value == pytest.approx(theirs.pop(key), rel=1e-12, abs=1e-15), key
                del mine[key]
        assert mine == theirs
