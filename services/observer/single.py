"""One sample through the observer with Python floats: the live service's fast path.

:func:`services.observer.runtime.observe` is vectorised: whatever the number of samples N, one
call makes about 60 numpy calls, so a single sample costs about as much as a few hundred. The
live observer mostly answers samples one at a time (one vehicle at 1 kHz, or each vehicle's
50 Hz sample on its own), where those calls were most of its latency (docs/benchmarks.md,
"Observer service"). :func:`observe_one` computes the same formulas from the same tables
(:func:`services.observer.runtime.interval_tables`, per node interval once per model) with
Python floats for the short element-wise steps (a numpy call costs about 1 us, as much as 20
float operations) and one numpy matrix-vector product for the rest: the interval's block matrix
(:func:`_block`: the envelope precision, the log-variance weights of a heteroscedastic sigma
and T, q, each node ``k``'s rows followed by the steps to node ``k + 1``) times
``[z, clip(z)^2, x, 1]``, blended afterwards as ``observe`` blends many samples
(``runtime._grouped_block``). The scheduling, the interpolated means and scales and so the
standardised regressors are those of ``observe`` bit for bit; the products are summed in
numpy's order, so the outputs, sigmas and envelope distance agree with ``observe`` to rounding
(tested at 1e-12 on every kind of model).

It answers only the ordinary case: a sample with an invalid input (non-finite, negative
airspeed, non-positive density or weight), an absurd magnitude (a standardised regressor beyond
1e100) or any non-finite result gives ``None``, and the caller hands it to ``observe``, which
flags it and says what is wrong.
"""

from __future__ import annotations

import bisect
import math
import operator
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from operator import mul
from typing import Any, NamedTuple

import numpy as np

from services.contract.messages import ESTIMATE_FLAGS
from services.observer.model import DERIVED_MEASUREMENTS, SIGMA_Z_CAP, ObserverModel
from services.observer.runtime import (
    ESTIMATE_VALUE_NAMES,
    NODE_EDGE_TOLERANCE,
    POSITIVE_INPUTS,
    IntervalTables,
    interval_tables,
)

__all__ = ["OneEstimate", "observe_one"]

_MAGNITUDE = 1e100
"""A sample whose standardised regressors reach this magnitude (an input far outside any
physical range, possible only when the service's ranges are switched off) goes to ``observe``:
its products could overflow, which ``observe`` handles under ``np.errstate``. (Below it the
products stay finite: |z|^2 times the tables' entries, and T x with |x| < 1e100 times a scale.)"""


class OneEstimate(NamedTuple):
    """The estimates of one sample.

    Attributes:
        values: Output name -> value, for each of
            :data:`~services.observer.runtime.ESTIMATE_VALUE_NAMES` the model provides, in
            that order (``mu`` is mu_hat) [SI units of the names].
        sigma: Same keys -> 1-sigma, same units.
        flags: The sample's flags, as the Estimate message lists them (``extrapolated``,
            ``off_envelope``; never ``invalid_input``: such a sample gives None).
    """

    values: dict[str, float]
    sigma: dict[str, float]
    flags: tuple[str, ...]


class _Interval(NamedTuple):
    """One node interval's tables for one sample: node ``k``'s values and the steps to node
    ``k + 1`` (``runtime.interval_tables``), as Python floats to interpolate, and its block."""

    standardise: tuple[list[float], list[float], list[float], list[float]]  # mean, step, scale, step
    tail: list[float]  # residual variances (or, heteroscedastic, sigma scales), envelope limit, mu RMS
    tail_step: list[float]
    block: np.ndarray  # _block


@dataclass(frozen=True)
class _Plan:
    """A model's tables for one sample at a time (from ``runtime.interval_tables``), and how to
    read a sample's inputs."""

    intervals: list[_Interval]  # per node interval (one for a one-node model)
    node_mu: list[float]
    read_inputs: Callable[[Mapping[str, float]], tuple[float | None, ...]]  # the model's inputs
    read_positive: Callable[[list[float]], tuple[float, ...]]  # of the inputs, those that must be > 0
    airspeed: int  # index of airspeed_m_s in the inputs
    a1s: int  # index of a1s_rad in the inputs (paper eq. 6; -1 when alpha_fus is regressed)
    read_regressors: Callable[[list[float]], tuple[float, ...]]  # of the inputs, the regressors (a
    # derived one's place holds the first input until it is computed)
    derived: tuple[tuple[int, str], ...]  # (regressor index, name) of the derived regressors
    outputs: tuple[str, ...]
    ordered: tuple[str, ...]
    hetero: bool
    regresses_alpha_fus: bool
    single_band_mu: float | None  # one-node model: its band in mu, else None
    tip_speed_m_s: float
    shaft_tilt_fwd_rad: float
    flags: dict[tuple[bool, bool], tuple[str, ...]]
    n_meas: int


def _interval(tables: IntervalTables, hetero: bool) -> _Interval:
    """The :class:`_Interval` of ``tables``."""
    per_output = tables.sigma_scale if hetero else tables.variance
    tail = [*per_output[0][:, 0].tolist(), tables.limit[0], tables.mu_rms[0]]
    tail_step = [*per_output[1][:, 0].tolist(), tables.limit[1], tables.mu_rms[1]]
    columns = (*tables.mean, *tables.scale)  # (n_meas, 1) each
    mean, mean_step, scale, scale_step = (column[:, 0].tolist() for column in columns)
    return _Interval((mean, mean_step, scale, scale_step), tail, tail_step, _block(tables, hetero))


def _block(tables: IntervalTables, hetero: bool) -> np.ndarray:
    """The interval's linear algebra as one matrix on the vector ``[z, clip(z)^2, x, 1]``
    (``clip(z)^2`` only with a heteroscedastic sigma), node ``k``'s rows each followed by the
    steps to node ``k + 1``: P_k z and S_k z (the envelope precision and its step); the
    log-variance sums with their offsets (heteroscedastic only); T_k x + q_k and its step.
    Shape (2 n_meas [+ 2 n_out] + 2 n_out, [2 n_meas | n_meas] + n_meas + 1)."""
    n_meas, n_out2 = tables.precision.shape[1], tables.linear.shape[0]
    n_z = 2 * n_meas if hetero else n_meas  # the columns of z (and clip(z)^2)
    block = np.zeros((2 * n_meas + (n_out2 if hetero else 0) + n_out2, n_z + n_meas + 1))
    block[: 2 * n_meas, :n_meas] = tables.precision
    if hetero:
        block[2 * n_meas : 2 * n_meas + n_out2, n_meas:n_z] = tables.sigma_weights
        block[2 * n_meas : 2 * n_meas + n_out2, -1] = tables.sigma_offset[:, 0]
    block[-n_out2:, n_z:-1] = tables.linear
    block[-n_out2:, -1] = tables.offset[:, 0]
    return block


def _getter(keys: Sequence[Any]) -> Callable[[Any], tuple[Any, ...]]:
    """``items -> tuple(items[k] for k in keys)``, as one C call (an itemgetter of one key gives
    the item alone, so it is wrapped; none gives the empty tuple)."""
    if not keys:
        return lambda items: ()
    if len(keys) == 1:
        one = operator.itemgetter(keys[0])
        return lambda items: (one(items),)
    return operator.itemgetter(*keys)


def _plan(model: ObserverModel) -> _Plan:
    """The model's :class:`_Plan`, cached on the (immutable) model."""
    cached = model.__dict__.get("_single_plan")
    if cached is not None:
        return cached
    hetero = model.sigma_model == "heteroscedastic"
    inputs = tuple(model.required_inputs)
    airspeed = inputs.index("airspeed_m_s")
    positive = [inputs.index(name) for name in POSITIVE_INPUTS if name in inputs]
    outputs = tuple(model.outputs)
    values = {*outputs, "mu"} | (set() if model.regresses_alpha_fus else {"alpha_fus_rad"})
    flags: dict[tuple[bool, bool], tuple[str, ...]] = {}
    for extrapolated in (False, True):
        for off_envelope in (False, True):
            on = (extrapolated, off_envelope, False)
            flags[extrapolated, off_envelope] = tuple(
                name for name, flag in zip(ESTIMATE_FLAGS, on, strict=True) if flag
            )
    plan = _Plan(
        intervals=[_interval(tables, hetero) for tables in interval_tables(model)],
        node_mu=[float(mu) for mu in model.node_mu],
        read_inputs=_getter(inputs),
        read_positive=_getter(positive),
        airspeed=airspeed,
        a1s=inputs.index("a1s_rad") if "a1s_rad" in inputs else -1,
        read_regressors=_getter([inputs.index(name) if name in inputs else 0 for name in model.measurements]),
        derived=tuple((j, name) for j, name in enumerate(model.measurements) if name in DERIVED_MEASUREMENTS),
        outputs=outputs,
        ordered=tuple(name for name in ESTIMATE_VALUE_NAMES if name in values),
        hetero=hetero,
        regresses_alpha_fus=model.regresses_alpha_fus,
        single_band_mu=model.band_m_s / model.tip_speed_m_s if model.n_nodes == 1 else None,
        tip_speed_m_s=float(model.tip_speed_m_s),
        shaft_tilt_fwd_rad=float(model.shaft_tilt_fwd_rad),
        flags=flags,
        n_meas=len(model.measurements),
    )
    object.__setattr__(model, "_single_plan", plan)
    return plan


def observe_one(model: ObserverModel, sample: Mapping[str, float]) -> OneEstimate | None:
    """The estimates of one sample, as :func:`~services.observer.runtime.observe` gives them.

    Args:
        model: The observer model.
        sample: Measurement field name -> value (a Measurement's fields; extra keys ignored).

    Returns:
        The estimates, or None when the sample needs ``observe`` (an invalid input, or a
        non-finite result).

    Raises:
        KeyError: A required input is missing.
    """
    plan = _plan(model)
    raw = plan.read_inputs(sample)
    if None in raw:  # an optional field left out
        return None
    numbers = list(map(float, raw))
    if not math.isfinite(sum(numbers)):  # a NaN or infinity among them (or a sum that overflows)
        return None
    if min(plan.read_positive(numbers), default=math.inf) <= 0 or numbers[plan.airspeed] < 0:
        return None
    x = list(plan.read_regressors(numbers))
    for j, derived in plan.derived:
        x[j] = float(DERIVED_MEASUREMENTS[derived][1](sample))
        if not math.isfinite(x[j]):
            return None
    airspeed = numbers[plan.airspeed]

    # Scheduling (runtime.schedule): bracketing nodes and weight, clamped outside the nodes.
    mu_hat = airspeed / plan.tip_speed_m_s
    mu = plan.node_mu
    if plan.single_band_mu is not None:
        extrapolated = abs(mu_hat - mu[0]) > plan.single_band_mu * (1 + 1e-12) + NODE_EDGE_TOLERANCE * mu[0]
        lo, w = 0, 0.0
    else:
        tol = NODE_EDGE_TOLERANCE
        extrapolated = mu_hat < mu[0] * (1 - tol) or mu_hat > mu[-1] * (1 + tol)
        clamped = min(max(mu_hat, mu[0]), mu[-1])
        lo = min(max(bisect.bisect_right(mu, clamped) - 1, 0), len(mu) - 2)
        w = (clamped - mu[lo]) / (mu[lo + 1] - mu[lo])
    interval = plan.intervals[lo]
    n_out, n_meas = len(plan.outputs), plan.n_meas

    # Python floats for the element-wise steps (a numpy call costs about 1 us, as much as 20
    # float operations; the interpolation c + w d and the standardisation in observe's order, so
    # the same bits), one numpy product with the interval's block (its node's rows and the steps,
    # blended afterwards as observe blends many samples).
    tail = [c + w * d for c, d in zip(interval.tail, interval.tail_step, strict=True)]
    standardise = zip(x, *interval.standardise, strict=True)
    z = [(xj - (m + w * dm)) / (s + w * ds) for xj, m, dm, s, ds in standardise]
    if not -_MAGNITUDE < min(z) <= max(z) < _MAGNITUDE:  # absurd: the products could overflow
        return None
    block = interval.block
    if plan.hetero:
        cap, cap2 = SIGMA_Z_CAP, SIGMA_Z_CAP * SIGMA_Z_CAP
        zc2 = [zj * zj if -cap < zj < cap else cap2 for zj in z]  # clip(z, -cap, cap)^2
        p = (block @ np.array(z + zc2 + x + [1.0])).tolist()
    else:
        p = (block @ np.array(z + x + [1.0])).tolist()
    # d2 = z (P_k + w S_k) z: the envelope distance
    d2 = sum(map(mul, z, p[:n_meas])) + w * sum(map(mul, z, p[n_meas : 2 * n_meas]))
    if not math.isfinite(d2):
        return None
    values: dict[str, float] = {}
    sigmas: dict[str, float] = {}
    lin, log_var = len(p) - 2 * n_out, 2 * n_meas  # where T x + q and the log-variances start in p
    for o, name in enumerate(plan.outputs):
        values[name] = p[lin + o] + w * p[lin + n_out + o]
        if plan.hetero:
            s = tail[o]
            var = s * s * math.exp(p[log_var + o] + w * p[log_var + n_out + o])
        else:
            var = tail[o]
        sigmas[name] = math.sqrt(max(var, 0.0))
    if not plan.regresses_alpha_fus:
        values["alpha_fus_rad"] = values["alpha_tpp_rad"] + plan.shaft_tilt_fwd_rad - numbers[plan.a1s]
        sigmas["alpha_fus_rad"] = sigmas["alpha_tpp_rad"]
    values["mu"] = mu_hat
    sigmas["mu"] = tail[-1]
    ordered = plan.ordered
    out_values = {name: values[name] for name in ordered}
    out_sigma = {name: sigmas[name] for name in ordered}
    # Sigmas are square roots or an RMS (never negative): a NaN or infinity anywhere shows in the sum.
    if not math.isfinite(sum(out_values.values()) + sum(out_sigma.values())):
        return None
    return OneEstimate(out_values, out_sigma, plan.flags[extrapolated, d2 > tail[-2]])
