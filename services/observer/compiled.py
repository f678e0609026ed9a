"""The observer's one-sample arithmetic compiled with numba: :func:`observe_one`'s kernel.

:func:`services.observer.single.observe_one` picks a sample's inputs out of its fields and
hands them to :func:`estimate`, which does the rest: the checks of the inputs, the derived
regressors, the scheduling in mu_hat, the standardised regressors, the envelope distance,
``T x + q``, the sigmas, alpha_fus (paper eq. 6). They are the formulas of
:func:`services.observer.runtime.observe` (the reference, vectorised over many samples) from
the same tables (:func:`services.observer.runtime.interval_tables`), summed in another order,
so the results agree to rounding (tested at 1e-12 on every kind of model). Why compile: in
Python floats the one-sample path cost about 50 us of CPU warm and twice that with the cold
caches of a live service answering at 1 kHz (one numpy call alone costs about 1 us warm, and
a dozen were left); compiled, the arithmetic is one call (docs/benchmarks.md, "One compiled
call per sample").

Compilation: ``numba.njit(cache=True)``, as the simulator's kernel (:mod:`services.sim.compiled`):
compiled once per machine and source change (a few seconds), then loaded from numba's cache.
Importing numba and loading the kernel still cost about a second, which a restarting observer
must not wait for, so :func:`services.observer.single.load_kernel` runs in the background and
``observe_one`` leaves every sample to ``observe`` until it is ready.

A model's tables are packed once (:func:`pack`, cached on the immutable model): how to read
the regressors and the outputs (``layout``, ``regressors``, ``order``: integer arrays) and the
numbers, one float64 array per node interval, rows:

* ``2 n_meas``: the envelope precision P_k, then its step to node k + 1 (columns ``:n_meas``);
* ``2 n_out`` (heteroscedastic sigma only): the log-variance weights of clip(z)^2 and their
  steps, the offsets in column ``n_meas``;
* ``2 n_out``: T_k and its step, q in column ``n_meas``;
* 4: the regressor means, their steps, the scales, their steps;
* 2: the per-output residual variances (heteroscedastic: sigma scales), the envelope limit
  and the mu_hat error RMS, then their steps.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from services.observer.model import (
    DERIVED_MEASUREMENTS,
    FLIGHT_PATH_MIN_AIRSPEED_M_S,
    SIGMA_Z_CAP,
    ObserverModel,
)
from services.observer.runtime import (
    ESTIMATE_VALUE_NAMES,
    NODE_EDGE_TOLERANCE,
    POSITIVE_INPUTS,
    interval_tables,
)

__all__ = ["DERIVED_KINDS", "MAGNITUDE", "Packed", "derived", "estimate", "pack"]

MAGNITUDE = 1e100
"""A sample whose standardised regressors reach this magnitude (an input far outside any
physical range, possible only when the service's ranges are switched off) is left to
``observe``: its products could overflow, which ``observe`` handles under ``np.errstate``."""


DERIVED_KINDS = {
    "dynamic_pressure_pa": 1,
    "load_n": 2,
    "load_over_density_m4_s2": 3,
    "flight_path_angle_rad": 4,
}
"""Code of each derived regressor in :func:`derived` (0: a measured field itself); its sources
are those of :data:`services.observer.model.DERIVED_MEASUREMENTS`, in that order."""
_ALPHA_FUS, _MU = -1, -2  # codes in Packed.order beside the regressed outputs' indices


class Packed(NamedTuple):
    """A model's tables as :func:`estimate` reads them (see the module docstring).

    Attributes:
        layout: (5,) int64: the inputs' indices of the airspeed and of a1s (-1: alpha_fus is
            regressed), of the (up to 2) inputs that must be positive (-1: none), and the
            index of alpha_tpp among the regressed outputs.
        regressors: (n_meas, 4) int64: per regressor, its :data:`DERIVED_KINDS` code and the
            indices of its sources among the inputs (-1 past the last).
        order: (n_values,) int64: per estimated value, in the order of
            :data:`~services.observer.runtime.ESTIMATE_VALUE_NAMES`, the index of the regressed
            output, or -1 (alpha_fus, eq. 6) or -2 (mu_hat).
        node_mu: (K,) the nodes' advance ratios [-].
        tables: (intervals, rows, columns) float64.
        spec: (8,) float64: n_out, heteroscedastic (1.0 or 0.0), a one-node model's band in
            mu (else -1), :data:`~services.observer.runtime.NODE_EDGE_TOLERANCE`, the sigma
            model's clip of z, :data:`MAGNITUDE`, the tip speed [m/s], the shaft's forward tilt
            [rad].
        names: The estimated values' names (``order``'s).
    """

    layout: np.ndarray
    regressors: np.ndarray
    order: np.ndarray
    node_mu: np.ndarray
    tables: np.ndarray
    spec: np.ndarray
    names: tuple[str, ...]


def pack(model: ObserverModel) -> Packed:
    """The model's :class:`Packed` tables, cached on the (immutable) model.

    Raises:
        KeyError: A derived regressor without a :data:`DERIVED_KINDS` code (a test keeps the
            two tables in step).
    """
    cached = model.__dict__.get("_compiled_tables")
    if cached is not None:
        return cached
    hetero = model.sigma_model == "heteroscedastic"
    n_out, n_meas = len(model.outputs), len(model.measurements)
    inputs = model.required_inputs
    positive = [inputs.index(name) for name in POSITIVE_INPUTS if name in inputs]
    a1s = -1 if model.regresses_alpha_fus else inputs.index("a1s_rad")
    alpha_tpp = model.outputs.index("alpha_tpp_rad")
    layout = np.array([inputs.index("airspeed_m_s"), a1s, *positive, *[-1] * (2 - len(positive)), alpha_tpp])
    regressors = np.full((n_meas, 4), -1, dtype=np.int64)
    for j, name in enumerate(model.measurements):
        if name in DERIVED_MEASUREMENTS:
            sources = DERIVED_MEASUREMENTS[name][0]
            regressors[j, : 1 + len(sources)] = [DERIVED_KINDS[name], *(inputs.index(s) for s in sources)]
        else:
            regressors[j, :2] = [0, inputs.index(name)]
    values = {*model.outputs, "mu"} | (set() if model.regresses_alpha_fus else {"alpha_fus_rad"})
    names = tuple(name for name in ESTIMATE_VALUE_NAMES if name in values)
    codes = {"mu": _MU} | ({} if model.regresses_alpha_fus else {"alpha_fus_rad": _ALPHA_FUS})
    order = np.array([model.outputs.index(n) if n in model.outputs else codes[n] for n in names])

    intervals = interval_tables(model)
    rows = 2 * n_meas + (2 * n_out if hetero else 0) + 2 * n_out + 6
    tables = np.zeros((len(intervals), rows, max(n_meas + 1, n_out + 2)))
    for k, t in enumerate(intervals):
        block = tables[k]
        block[: 2 * n_meas, :n_meas] = t.precision
        r = 2 * n_meas
        if hetero:
            block[r : r + 2 * n_out, :n_meas] = t.sigma_weights
            block[r : r + 2 * n_out, n_meas] = t.sigma_offset[:, 0]
            r += 2 * n_out
        block[r : r + 2 * n_out, :n_meas] = t.linear
        block[r : r + 2 * n_out, n_meas] = t.offset[:, 0]
        r += 2 * n_out
        for column in (*t.mean, *t.scale):
            block[r, :n_meas] = column[:, 0]
            r += 1
        per_output = t.sigma_scale if hetero else t.variance
        for i in range(2):
            block[r + i, :n_out] = per_output[i][:, 0]
            block[r + i, n_out] = t.limit[i]
            block[r + i, n_out + 1] = t.mu_rms[i]
    single_band = model.band_m_s / model.tip_speed_m_s if model.n_nodes == 1 else -1.0
    spec = [n_out, 1.0 if hetero else 0.0, single_band, NODE_EDGE_TOLERANCE, SIGMA_Z_CAP, MAGNITUDE]
    spec += [model.tip_speed_m_s, model.shaft_tilt_fwd_rad]
    packed = Packed(
        layout.astype(np.int64),
        regressors,
        order.astype(np.int64),
        np.array(model.node_mu, dtype=np.float64),
        tables,
        np.array(spec, dtype=np.float64),
        names,
    )
    object.__setattr__(model, "_compiled_tables", packed)
    return packed


@numba.njit(cache=True, nogil=True)
def derived(kind, a, b, c):
    """The derived regressor ``kind`` (:data:`DERIVED_KINDS`) of its sources ``a, b, c``, in
    the order of :data:`~services.observer.model.DERIVED_MEASUREMENTS` (unused ones ignored);
    the formulas of :mod:`services.observer.model`, whose docstrings cite them:
    1: rho V^2 / 2 [Pa]; 2: n_z W [N]; 3: n_z W / rho (NaN unless rho > 0) [m^4/s^2];
    4: asin(clip(V_z / max(V, 1 m/s), -1, 1)) [rad]."""
    if kind == 1:
        return 0.5 * a * b**2
    if kind == 2:
        return a * b
    if kind == 3:
        return a * b / c if c > 0 else math.nan
    ratio = a / max(b, FLIGHT_PATH_MIN_AIRSPEED_M_S)
    return math.asin(min(max(ratio, -1.0), 1.0)) if ratio == ratio else math.nan


@numba.njit(cache=True, nogil=True)
def estimate(raw, layout, regressors, order, node_mu, tables, spec, out):
    """One sample's estimates from its inputs.

    Args:
        raw: (n_inputs,) the model's inputs (``ObserverModel.required_inputs``), a tuple of
            floats [SI units of their names].
        layout, regressors, order, node_mu, tables, spec: :class:`Packed`.
        out: (2 n_values + 2,) written: the estimated values (``order``), their 1-sigma, then
            off_envelope (1.0: the envelope distance d2 above the interpolated limit) and
            extrapolated (1.0: mu_hat beyond the end nodes, or a one-node model's band) [SI].

    Returns:
        0 when ``out`` holds the estimates; 1 when the sample is left to ``observe``: an
        invalid input (non-finite, negative airspeed, non-positive density or weight), a
        standardised regressor beyond :data:`MAGNITUDE`, or a non-finite output or sigma.

    Scheduling as ``runtime.schedule`` (bracketing nodes, clamped outside them), the rest as
    ``runtime._grouped_block``: z = (x - m(w)) / s(w) with the mean and scale interpolated,
    d2 = z . (P_k z) + w z . (S_k z), each output c_k x + q_k + w (s_k x + dq_k), and a
    heteroscedastic variance s(w)^2 exp(l_k . clip(z)^2 + o_k + w (dl_k . clip(z)^2 + do_k)).
    """
    total = 0.0
    for value in raw:
        total += value
    if not math.isfinite(total):  # a NaN or infinity among them (or a sum that overflows)
        return 1
    airspeed = raw[layout[0]]
    if airspeed < 0 or (layout[2] >= 0 and raw[layout[2]] <= 0) or (layout[3] >= 0 and raw[layout[3]] <= 0):
        return 1
    n_meas = regressors.shape[0]
    x = np.empty(n_meas)
    for j in range(n_meas):
        kind, a = regressors[j, 0], regressors[j, 1]
        if kind == 0:
            x[j] = raw[a]
        else:
            b = raw[regressors[j, 2]]
            c = raw[regressors[j, 3]] if regressors[j, 3] >= 0 else 0.0
            x[j] = derived(kind, raw[a], b, c)
            if not math.isfinite(x[j]):
                return 1

    n_out = int(spec[0])
    hetero = spec[1] > 0.0
    single_band, tol, cap, magnitude = spec[2], spec[3], spec[4], spec[5]
    mu_hat = airspeed / spec[6]
    n = node_mu.shape[0]
    if single_band >= 0.0:
        extrapolated = abs(mu_hat - node_mu[0]) > single_band * (1 + 1e-12) + tol * node_mu[0]
        lo, w = 0, 0.0
    else:
        extrapolated = mu_hat < node_mu[0] * (1 - tol) or mu_hat > node_mu[n - 1] * (1 + tol)
        clamped = min(max(mu_hat, node_mu[0]), node_mu[n - 1])
        lo = min(max(np.searchsorted(node_mu, clamped, side="right") - 1, 0), n - 2)
        w = (clamped - node_mu[lo]) / (node_mu[lo + 1] - node_mu[lo])
    t = tables[lo]
    r_sigma = 2 * n_meas
    r_linear = r_sigma + (2 * n_out if hetero else 0)
    r_standardise = r_linear + 2 * n_out
    r_tail = r_standardise + 4

    z = np.empty(n_meas)
    for j in range(n_meas):
        mean = t[r_standardise, j] + w * t[r_standardise + 1, j]
        zj = (x[j] - mean) / (t[r_standardise + 2, j] + w * t[r_standardise + 3, j])
        if not -magnitude < zj < magnitude:
            return 1
        z[j] = zj
    at_node, step = 0.0, 0.0
    for i in range(n_meas):
        pz, sz = 0.0, 0.0
        for j in range(n_meas):
            pz += t[i, j] * z[j]
            sz += t[n_meas + i, j] * z[j]
        at_node += z[i] * pz
        step += z[i] * sz
    d2 = at_node + w * step

    value = np.empty(n_out)
    sigma = np.empty(n_out)
    for o in range(n_out):
        v0, v1 = t[r_linear + o, n_meas], t[r_linear + n_out + o, n_meas]
        for j in range(n_meas):
            v0 += t[r_linear + o, j] * x[j]
            v1 += t[r_linear + n_out + o, j] * x[j]
        value[o] = v0 + w * v1
        tail = t[r_tail, o] + w * t[r_tail + 1, o]
        if hetero:
            l0, l1 = t[r_sigma + o, n_meas], t[r_sigma + n_out + o, n_meas]
            for j in range(n_meas):
                zc2 = z[j] * z[j] if -cap < z[j] < cap else cap * cap
                l0 += t[r_sigma + o, j] * zc2
                l1 += t[r_sigma + n_out + o, j] * zc2
            var = tail * tail * math.exp(l0 + w * l1)
        else:
            var = tail
        sigma[o] = math.sqrt(max(var, 0.0))
    limit = t[r_tail, n_out] + w * t[r_tail + 1, n_out]
    mu_sigma = t[r_tail, n_out + 1] + w * t[r_tail + 1, n_out + 1]

    n_values = order.shape[0]
    total = 0.0
    for i in range(n_values):
        code = order[i]
        if code >= 0:
            out[i], out[n_values + i] = value[code], sigma[code]
        elif code == -1:  # paper eq. 6: alpha_fus = alpha_TPP + shaft tilt - a1s
            out[i] = value[layout[4]] + spec[7] - raw[layout[1]]
            out[n_values + i] = sigma[layout[4]]
        else:
            out[i], out[n_values + i] = mu_hat, mu_sigma
        total += out[i] + out[n_values + i]
    out[2 * n_values] = 1.0 if d2 > limit else 0.0
    out[2 * n_values + 1] = 1.0 if extrapolated else 0.0
    # Sigmas are square roots or an RMS (never negative): a NaN or infinity shows in the sum.
    return 0 if math.isfinite(total + d2) else 1
