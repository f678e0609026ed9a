"""The identified observer ``s = T(mu) m + q(mu)`` as data (paper eq. 1), independent of any file format.

An :class:`ObserverModel` holds, for each reference airspeed node k, the coefficient matrix
``T_k`` (n_out x n_meas) and offset ``q_k`` (n_out,) in physical units (output unit per
measurement unit), the regressor scaling the fit used, the residual covariance and the fit
statistics. It also carries what scheduling needs (rotor tip speed), what eq. 6 needs (mast
forward tilt i_w) and where it came from (flights with their sha256).

``to_dict`` gives the canonical JSON-able form (the model file, see
:mod:`services.observer.model_file`); the model id is a hash of that form, so two models with
the same content have the same id and any edit of a file is detected on load.

The model also describes its identification envelope: per node, the covariance of the
standardised regressors over the node's samples (plus a measurement-resolution allowance) and
a limit on the squared Mahalanobis distance, so the runtime can flag a measurement that lies
off the cloud of the training samples (``off_envelope``, see
:mod:`services.observer.runtime`).

Pure numpy: no pydantic, no file I/O here.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from services.contract.messages import MEASUREMENT_FIELDS

__all__ = [
    "AUGMENTED_MEASUREMENTS",
    "BUS_MEASUREMENTS",
    "DERIVED_MEASUREMENTS",
    "ENVELOPE_STATISTIC",
    "ESTIMATORS",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "KNOT_M_S",
    "MEASUREMENT_SETS",
    "OBSERVED_OUTPUTS",
    "PAPER_OUTPUTS",
    "READABLE_FORMAT_VERSIONS",
    "REQUIRED_OUTPUTS",
    "SIGMA_MODELS",
    "SIGMA_STATISTIC",
    "SIGMA_Z_CAP",
    "STANDARD_MEASUREMENTS",
    "FlightRecord",
    "NodeFit",
    "ObserverModel",
    "Provenance",
    "canonical_json",
    "content_id",
    "derive_measurement",
    "known_measurements",
    "to_dict",
    "unit_of",
]

FORMAT_NAME = "rotorstate.observer-model"
"""Value of the ``format`` key of a model file."""
FORMAT_VERSION = 3
"""Version of the model file layout written by this code (``format_version``); 2 added the
identification envelope (per node ``envelope``, top-level ``envelope``), 3 the estimator (per
node ridge penalties) and the sigma model (per node heteroscedastic log-variance coefficients).
Version 2 files still load (ordinary least squares, constant sigma)."""
READABLE_FORMAT_VERSIONS = (2, 3)
"""Model file versions this code reads."""
ESTIMATORS = ("ols", "ridge")
"""Per-node estimators: ordinary least squares (paper eq. 4) or ridge regression with the
penalty chosen by cross-validation over held-out identification flights."""
SIGMA_MODELS = ("constant", "heteroscedastic")
"""How the 1-sigma of an output is computed: the node's residual standard deviation, or
``scale * sqrt(exp(offset + sum_j w_j z_j^2))`` of the standardised regressors z, fitted to the
cross-validated residuals of held-out flights and calibrated on them."""
SIGMA_Z_CAP = 6.0
"""Standardised regressors enter the sigma model clipped to +-6 (a wild input cannot make the
sigma overflow; it is flagged off_envelope anyway)."""
SIGMA_STATISTIC = (
    "sigma = scale * sqrt(exp(log_variance_offset + sum_j log_variance_weights_j * z_j^2)), "
    "z = clip((m - regressor_mean) / regressor_scale, -6, 6); coefficients interpolated linearly in mu_hat"
)
"""How the runtime computes a heteroscedastic sigma (recorded in the model file)."""

ENVELOPE_STATISTIC = (
    "d2 = z^T P z, z = (m - regressor_mean) / regressor_scale, P = inverse of the node's envelope "
    "covariance; mean, scale, P and d2_limit interpolated linearly in mu_hat like the coefficients; "
    "estimate flagged off_envelope when d2 > d2_limit"
)
"""How the runtime tests the envelope (recorded in the model file)."""

KNOT_M_S = 1852.0 / 3600.0
"""One knot [m/s] (international nautical mile per hour)."""

STANDARD_MEASUREMENTS: tuple[str, ...] = ("a0_rad", "a1s_rad", "b1s_rad", "rho_kg_m3", "weight_n")
"""Measurement array m = {a0, a1s, b1s, rho, W} of the original observer (paper eq. 1)."""
AUGMENTED_MEASUREMENTS: tuple[str, ...] = (*STANDARD_MEASUREMENTS, "theta_tr_rad")
"""Augmented array m_aug = {a0, a1s, b1s, rho, W, theta_TR} (paper eq. 5)."""
BUS_MEASUREMENTS: tuple[str, ...] = (
    "a0_rad",
    "a1s_rad",
    "b1s_rad",
    "rho_kg_m3",
    "load_over_density_m4_s2",
    "theta_tr_rad",
    "theta0_rad",
    "theta1s_rad",
    "theta1c_rad",
    "n_x",
    "n_y",
    "phi_rad",
    "theta_rad",
    "p_rad_s",
    "q_rad_s",
    "r_rad_s",
    "flight_path_angle_rad",
)
"""The data bus (beyond the paper): flapping, density, the load the rotor carries over the
density (n_z W / rho, proportional to the thrust coefficient it needs, in place of W), the
tail-rotor and main-rotor controls, the in-plane load factors, the attitudes, the body rates and
the flight-path angle from the vertical speed and the airspeed."""
MEASUREMENT_SETS: dict[str, tuple[str, ...]] = {
    "standard": STANDARD_MEASUREMENTS,
    "augmented": AUGMENTED_MEASUREMENTS,
    "bus": BUS_MEASUREMENTS,
}
"""Named measurement sets (``rotorstate identify --measurements``)."""

OBSERVED_OUTPUTS: tuple[str, ...] = ("alpha_tpp_rad", "c_t", "beta_rad", "alpha_fus_rad")
"""Outputs a model may regress, in this order (Truth / Estimate field names). A model that does
not regress alpha_fus_rad derives it from paper eq. 6."""
PAPER_OUTPUTS: tuple[str, ...] = ("alpha_tpp_rad", "c_t", "beta_rad")
"""Outputs the paper's observers regress (alpha_fus from eq. 6)."""
REQUIRED_OUTPUTS: tuple[str, ...] = ("alpha_tpp_rad", "c_t")
"""Outputs every model has (the Estimate message requires them; alpha_fus needs alpha_tpp)."""


def _dynamic_pressure(columns: Mapping[str, np.ndarray]) -> np.ndarray:
    """q = rho V^2 / 2 [Pa] from measured density [kg/m^3] and true airspeed [m/s]."""
    return 0.5 * columns["rho_kg_m3"] * columns["airspeed_m_s"] ** 2


def _load(columns: Mapping[str, np.ndarray]) -> np.ndarray:
    """n_z W [N]: the weight times the normal load factor, the force the rotor and airframe carry
    (in a turn the rotor carries n W, not W; docs/paper/report.md, claim 9)."""
    n_z, weight = columns["n_z"], columns["weight_n"]
    if isinstance(n_z, float) and isinstance(weight, float):  # one sample (observe_one)
        return n_z * weight
    return np.asarray(n_z) * np.asarray(weight)


def _load_over_density(columns: Mapping[str, np.ndarray]) -> np.ndarray:
    """n_z W / rho [m^4/s^2]: proportional to the thrust coefficient the load needs,
    C_T ~ n_z W / (rho A (Omega R)^2) (Prouty 2002 ch. 1 definition of C_T).

    NaN where the density is not positive (or NaN): no such sample has a load over density,
    and the observer flags it ``invalid_input`` (a non-positive density is an invalid input
    anyway); dividing would only add a divide-by-zero warning.
    """
    load, rho = _load(columns), columns["rho_kg_m3"]
    if isinstance(rho, float):  # one sample in Python floats (observe_one): no array machinery
        return load / rho if rho > 0 else np.float64(np.nan)
    rho = np.asarray(rho, dtype=np.float64)
    return load / np.where(rho > 0, rho, np.nan)  # a NaN divisor gives NaN without a warning


FLIGHT_PATH_MIN_AIRSPEED_M_S = 1.0
"""Airspeed floor [m/s] of the flight-path angle (hover: the ratio stays finite)."""


def _flight_path_angle(columns: Mapping[str, np.ndarray]) -> np.ndarray:
    """gamma = asin(V_z / V) [rad], climbing positive, from the vertical speed [m/s] and the
    true airspeed [m/s] (floored at :data:`FLIGHT_PATH_MIN_AIRSPEED_M_S`, ratio clipped to
    [-1, 1]): the air-relative flight-path angle in still air (Etkin and Reid, "Dynamics of
    Flight", 3rd ed., 1996, section 4.2: gamma = theta - alpha in wings-level flight without
    sideslip, which is what makes it informative for the fuselage and tip-path-plane angles of
    attack once the attitude is measured)."""
    airspeed, vertical = columns["airspeed_m_s"], columns["vertical_speed_m_s"]
    if isinstance(airspeed, float) and isinstance(vertical, float):  # one sample (observe_one)
        ratio = vertical / max(airspeed, FLIGHT_PATH_MIN_AIRSPEED_M_S)
        return math.asin(min(max(ratio, -1.0), 1.0))  # NaN stays NaN; as np.clip, an infinity clips
    speed = np.maximum(np.asarray(airspeed, dtype=np.float64), FLIGHT_PATH_MIN_AIRSPEED_M_S)
    return np.arcsin(np.clip(np.asarray(vertical, dtype=np.float64) / speed, -1.0, 1.0))


DERIVED_MEASUREMENTS: dict[str, tuple[tuple[str, ...], Callable[[Mapping[str, np.ndarray]], np.ndarray]]] = {
    "dynamic_pressure_pa": (("rho_kg_m3", "airspeed_m_s"), _dynamic_pressure),
    "load_n": (("n_z", "weight_n"), _load),
    "load_over_density_m4_s2": (("n_z", "weight_n", "rho_kg_m3"), _load_over_density),
    "flight_path_angle_rad": (("vertical_speed_m_s", "airspeed_m_s"), _flight_path_angle),
}
"""Regressors computed from Measurement fields: name -> (source fields, function)."""

_UNIT_SUFFIXES = (
    ("_m4_s2", "m^4/s^2"),
    ("_rad_s", "rad/s"),
    ("_kg_m3", "kg/m^3"),
    ("_m_s", "m/s"),
    ("_rad", "rad"),
    ("_pa", "Pa"),
    ("_n", "N"),
    ("_m", "m"),
    ("_k", "K"),
)


def unit_of(name: str) -> str:
    """Unit of a wire-style name from its suffix (``"a0_rad"`` -> ``"rad"``); ``"-"`` if none."""
    for suffix, unit in _UNIT_SUFFIXES:
        if name.endswith(suffix):
            return unit
    return "-"


def known_measurements() -> tuple[str, ...]:
    """Every name a model may use as a regressor: Measurement fields and derived ones."""
    return (*MEASUREMENT_FIELDS, *DERIVED_MEASUREMENTS)


def derive_measurement(name: str, columns: Mapping[str, np.ndarray]) -> np.ndarray:
    """Column ``name`` from Measurement columns: the field itself, or a derived regressor.

    Raises:
        KeyError: A needed Measurement field is missing from ``columns``.
    """
    if name in DERIVED_MEASUREMENTS:
        _, function = DERIVED_MEASUREMENTS[name]
        return np.asarray(function(columns), dtype=np.float64)
    return np.asarray(columns[name], dtype=np.float64)


@dataclass(frozen=True)
class NodeFit:
    """Fit statistics of one node, measured on the node's identification samples.

    Attributes:
        samples: Number of samples in the band [-].
        flights: Number of flights contributing samples [-].
        rank: Rank of the scaled regressor matrix [Z, 1] [-] (full rank: n_meas + 1).
        condition_number: 2-norm condition number of the scaled regressor matrix [-].
        rms_residual: RMS of (fit - truth) per output, output units.
        airspeed_min_m_s: Lowest measured airspeed among the samples [m/s].
        airspeed_max_m_s: Highest measured airspeed among the samples [m/s].
        mu_hat_error_mean: Mean of mu_hat - mu over the samples [-] (scheduling bias).
        mu_hat_error_rms: RMS of mu_hat - mu over the samples [-].
    """

    samples: int
    flights: int
    rank: int
    condition_number: float
    rms_residual: tuple[float, ...]
    airspeed_min_m_s: float
    airspeed_max_m_s: float
    mu_hat_error_mean: float
    mu_hat_error_rms: float


@dataclass(frozen=True)
class FlightRecord:
    """One training flight: file name, content hash, vehicle, campaign, samples used."""

    name: str
    sha256: str
    vehicle: str
    campaign: str
    samples: int


@dataclass(frozen=True)
class Provenance:
    """Where a model came from.

    Attributes:
        flights: The training flights (after the segment filter; ``samples`` counts the
            samples kept, whether or not they fell in a node's band).
        campaigns: Distinct campaign names of the flights (metadata ``campaign``).
        exclude_segments: Truth segments left out of identification (e.g. ``"settle"``).
        software: Producing software and version, e.g. ``"rotorstate 0.1.0"``.
    """

    flights: tuple[FlightRecord, ...]
    campaigns: tuple[str, ...]
    exclude_segments: tuple[str, ...]
    software: str


def _frozen(array: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    out = np.array(array, dtype=np.float64)
    if out.shape != shape:
        raise ValueError(f"{name} has shape {out.shape}, expected {shape}")
    if not np.all(np.isfinite(out)):
        raise ValueError(f"{name} holds non-finite values")
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class ObserverModel:
    """An airspeed-scheduled linear observer (paper eqs. 1-6), K nodes.

    Attributes:
        measurement_set: Label of the measurement set (``standard``, ``augmented``, or a
            free label for another set).
        measurements: Regressor names m, n_meas of them (wire names with units).
        outputs: Regressed outputs s, n_out of them (subset of :data:`OBSERVED_OUTPUTS` in
            that order, always with alpha_tpp_rad and c_t).
        node_airspeed_m_s: Reference airspeeds (K,) [m/s], strictly increasing.
        node_mu: Reference advance ratios (K,) [-], ``node_airspeed_m_s / tip_speed_m_s``.
        T: Coefficients (K, n_out, n_meas), output unit per measurement unit.
        q: Offsets (K, n_out), output units.
        regressor_mean: Mean of each regressor over the node's samples (K, n_meas).
        regressor_scale: Standard deviation of each regressor over the node's samples
            (K, n_meas), > 0; the fit solved for coefficients of (m - mean) / scale.
        residual_cov: Residual covariance per node (K, n_out, n_out), output units squared,
            R^T R / (N - n_meas - 1).
        envelope_cov: Covariance of the standardised regressors ``(m - mean) / scale`` over
            the node's samples plus ``diag((envelope_allowance / scale)^2)`` (K, n_meas,
            n_meas) [-], symmetric positive definite.
        envelope_d2_limit: Largest squared Mahalanobis distance inside the envelope (K,) [-].
        envelope_allowance: Measurement resolution the envelope tolerates beyond the
            training spread, 1-sigma per node and regressor (K, n_meas), regressor units.
        envelope_resolution_deg: The flapping resolution the allowances were derived from [deg].
        fits: Fit statistics per node (K,).
        band_m_s: Half-width of the airspeed band around each node [m/s].
        tip_speed_m_s: Rotor tip speed Omega R used for scheduling [m/s].
        shaft_tilt_fwd_rad: Mast forward tilt i_w relative to the fuselage roll axis [rad]
            (paper eq. 6).
        airframe: Airframe name of the training flights.
        rotor_radius_m: Rotor radius R [m], if known (informative only).
        provenance: Training flights and settings.
        min_samples: Minimum samples per node the identification demanded [-].
        max_condition: Largest condition number the identification accepted [-].
        estimator: ``ols`` or ``ridge`` (:data:`ESTIMATORS`).
        ridge_lambda: Ridge penalty per node and output (K, n_out) [-], on standardised
            regressors (0 for ordinary least squares).
        sigma_model: ``constant`` or ``heteroscedastic`` (:data:`SIGMA_MODELS`).
        sigma_offset: Log-variance offset per node and output (K, n_out), output units
            squared under the log (heteroscedastic sigma only; zeros otherwise).
        sigma_weights: Log-variance weight of each squared standardised regressor (K, n_out,
            n_meas) [-].
        sigma_scale: Calibration factor of the sigma (K, n_out) [-].
        format_version: Model file layout version.
        model_id: Content hash, ``<measurement_set>-<12 hex>`` (computed, not given).
    """

    measurement_set: str
    measurements: tuple[str, ...]
    outputs: tuple[str, ...]
    node_airspeed_m_s: np.ndarray
    node_mu: np.ndarray
    T: np.ndarray
    q: np.ndarray
    regressor_mean: np.ndarray
    regressor_scale: np.ndarray
    residual_cov: np.ndarray
    envelope_cov: np.ndarray
    envelope_d2_limit: np.ndarray
    envelope_allowance: np.ndarray
    envelope_resolution_deg: float
    fits: tuple[NodeFit, ...]
    band_m_s: float
    tip_speed_m_s: float
    shaft_tilt_fwd_rad: float
    airframe: str
    rotor_radius_m: float | None
    provenance: Provenance
    min_samples: int
    max_condition: float
    estimator: str = "ols"
    ridge_lambda: np.ndarray | None = None
    sigma_model: str = "constant"
    sigma_offset: np.ndarray | None = None
    sigma_weights: np.ndarray | None = None
    sigma_scale: np.ndarray | None = None
    format_version: int = FORMAT_VERSION
    model_id: str = field(init=False)

    def __post_init__(self) -> None:
        measurements, outputs = tuple(self.measurements), tuple(self.outputs)
        object.__setattr__(self, "measurements", measurements)
        object.__setattr__(self, "outputs", outputs)
        object.__setattr__(self, "fits", tuple(self.fits))
        if self.format_version not in READABLE_FORMAT_VERSIONS:
            raise ValueError(f"format_version {self.format_version} is not one of {READABLE_FORMAT_VERSIONS}")
        label = self.measurement_set
        if not (0 < len(label) <= 64 and label.isascii() and label.replace("_", "").isalnum()):
            raise ValueError(f"measurement_set {label!r} must be a label of 1..64 characters [A-Za-z0-9_]")
        known = known_measurements()
        if not measurements or len(set(measurements)) != len(measurements):
            raise ValueError("measurements must be a non-empty list of distinct names")
        unknown = [m for m in measurements if m not in known]
        if unknown:
            raise ValueError(f"unknown measurements {unknown}; known: {', '.join(known)}")
        if any(o not in OBSERVED_OUTPUTS for o in outputs) or len(set(outputs)) != len(outputs):
            raise ValueError(f"outputs {list(outputs)} must be distinct names among {OBSERVED_OUTPUTS}")
        if list(outputs) != [o for o in OBSERVED_OUTPUTS if o in outputs]:
            raise ValueError(f"outputs must follow the order {OBSERVED_OUTPUTS}")
        missing = [o for o in REQUIRED_OUTPUTS if o not in outputs]
        if missing:
            raise ValueError(f"outputs lack {missing}: every model estimates {REQUIRED_OUTPUTS}")
        k = int(np.shape(self.node_airspeed_m_s)[0]) if np.ndim(self.node_airspeed_m_s) == 1 else -1
        if k < 1:
            raise ValueError("node_airspeed_m_s must be a non-empty 1-D array")
        n_out, n_meas = len(outputs), len(measurements)
        defaults = {
            "ridge_lambda": np.zeros((k, n_out)),
            "sigma_offset": np.zeros((k, n_out)),
            "sigma_weights": np.zeros((k, n_out, n_meas)),
            "sigma_scale": np.ones((k, n_out)),
        }
        for name, default in defaults.items():
            if getattr(self, name) is None:
                object.__setattr__(self, name, default)
        for name, shape in (
            ("node_airspeed_m_s", (k,)),
            ("node_mu", (k,)),
            ("T", (k, n_out, n_meas)),
            ("q", (k, n_out)),
            ("regressor_mean", (k, n_meas)),
            ("regressor_scale", (k, n_meas)),
            ("residual_cov", (k, n_out, n_out)),
            ("envelope_cov", (k, n_meas, n_meas)),
            ("envelope_d2_limit", (k,)),
            ("envelope_allowance", (k, n_meas)),
            ("ridge_lambda", (k, n_out)),
            ("sigma_offset", (k, n_out)),
            ("sigma_weights", (k, n_out, n_meas)),
            ("sigma_scale", (k, n_out)),
        ):
            object.__setattr__(self, name, _frozen(getattr(self, name), shape, name))
        self._check_method()
        self._check_scalars()
        if np.any(np.diff(self.node_airspeed_m_s) <= 0) or self.node_airspeed_m_s[0] < 0:
            raise ValueError("node airspeeds must be >= 0 and strictly increasing")
        expected_mu = self.node_airspeed_m_s / self.tip_speed_m_s
        if not np.allclose(self.node_mu, expected_mu, rtol=1e-12, atol=0.0):
            raise ValueError("node_mu differs from node_airspeed_m_s / tip_speed_m_s")
        if np.any(self.regressor_scale <= 0):
            raise ValueError("regressor_scale must be > 0")
        diag = np.diagonal(self.residual_cov, axis1=1, axis2=2)
        sym = np.allclose(self.residual_cov, np.swapaxes(self.residual_cov, 1, 2), rtol=1e-9, atol=0.0)
        if np.any(diag < 0) or not sym:
            raise ValueError("residual_cov must be symmetric with a non-negative diagonal")
        self._check_envelope()
        if len(self.fits) != k:
            raise ValueError(f"fits has {len(self.fits)} entries, expected {k} (one per node)")
        for fit in self.fits:
            if len(fit.rms_residual) != n_out:
                raise ValueError(
                    f"a node fit has {len(fit.rms_residual)} rms_residual values, expected {n_out}"
                )
        object.__setattr__(self, "model_id", content_id(self))

    def _check_method(self) -> None:
        if self.estimator not in ESTIMATORS:
            raise ValueError(f"estimator {self.estimator!r} is not one of {ESTIMATORS}")
        if self.sigma_model not in SIGMA_MODELS:
            raise ValueError(f"sigma_model {self.sigma_model!r} is not one of {SIGMA_MODELS}")
        if np.any(self.ridge_lambda < 0) or (self.estimator == "ols" and np.any(self.ridge_lambda != 0)):
            raise ValueError("ridge_lambda must be >= 0, and 0 for ordinary least squares")
        if np.any(self.sigma_scale <= 0):
            raise ValueError("sigma_scale must be > 0")
        if self.format_version == 2 and (
            self.estimator != "ols" or self.sigma_model != "constant" or "alpha_fus_rad" in self.outputs
        ):
            raise ValueError("format_version 2 models are ordinary least squares with a constant sigma")

    def _check_envelope(self) -> None:
        cov = self.envelope_cov
        if not np.allclose(cov, np.swapaxes(cov, 1, 2), rtol=1e-9, atol=1e-15):
            raise ValueError("envelope_cov must be symmetric")
        try:
            np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:
            raise ValueError("envelope_cov must be positive definite") from None
        if np.any(self.envelope_d2_limit <= 0):
            raise ValueError("envelope_d2_limit must be > 0")
        if np.any(self.envelope_allowance < 0):
            raise ValueError("envelope_allowance must be >= 0")

    def _check_scalars(self) -> None:
        checks = (
            ("band_m_s", self.band_m_s, lambda v: v > 0),
            ("tip_speed_m_s", self.tip_speed_m_s, lambda v: v > 0),
            ("shaft_tilt_fwd_rad", self.shaft_tilt_fwd_rad, lambda v: abs(v) < math.pi / 2),
            ("max_condition", self.max_condition, lambda v: v >= 1),
            ("envelope_resolution_deg", self.envelope_resolution_deg, lambda v: v >= 0),
        )
        for name, value, ok in checks:
            if not (isinstance(value, int | float) and math.isfinite(value) and ok(value)):
                raise ValueError(f"{name} = {value!r} is not a valid value")
        if self.rotor_radius_m is not None and not (
            math.isfinite(self.rotor_radius_m) and self.rotor_radius_m > 0
        ):
            raise ValueError(f"rotor_radius_m = {self.rotor_radius_m!r} must be > 0 or None")
        if not isinstance(self.min_samples, int) or self.min_samples < len(self.measurements) + 2:
            raise ValueError(f"min_samples = {self.min_samples!r} must be an int >= n_meas + 2")

    @property
    def n_nodes(self) -> int:
        """Number of airspeed nodes K."""
        return int(self.node_mu.shape[0])

    @property
    def node_airspeed_kn(self) -> np.ndarray:
        """Reference airspeeds (K,) [kn]."""
        return self.node_airspeed_m_s / KNOT_M_S

    @property
    def has_beta(self) -> bool:
        """Whether the model estimates the sideslip beta."""
        return "beta_rad" in self.outputs

    @property
    def regresses_alpha_fus(self) -> bool:
        """Whether alpha_fus is regressed (otherwise paper eq. 6 gives it)."""
        return "alpha_fus_rad" in self.outputs

    @property
    def required_inputs(self) -> tuple[str, ...]:
        """Measurement fields ``observe`` needs: the regressors' sources, a1s (eq. 6, unless
        alpha_fus is regressed), airspeed."""
        needed: list[str] = []
        for name in self.measurements:
            sources = DERIVED_MEASUREMENTS[name][0] if name in DERIVED_MEASUREMENTS else (name,)
            needed.extend(s for s in sources if s not in needed)
        eq6 = () if self.regresses_alpha_fus else ("a1s_rad",)
        needed.extend(s for s in (*eq6, "airspeed_m_s") if s not in needed)
        return tuple(needed)

    def coefficient(self, output: str, measurement: str) -> np.ndarray:
        """Nodal values (K,) of d output / d measurement, e.g. d alpha_TPP / d theta_TR (fig. 6)."""
        return self.T[:, self.outputs.index(output), self.measurements.index(measurement)].copy()


def to_dict(model: ObserverModel) -> dict[str, Any]:
    """The canonical JSON-able form of ``model`` (the model file's content)."""
    nodes = []
    for k, fit in enumerate(model.fits):
        nodes.append(
            {
                "airspeed_m_s": float(model.node_airspeed_m_s[k]),
                "airspeed_kn": float(model.node_airspeed_m_s[k] / KNOT_M_S),
                "mu": float(model.node_mu[k]),
                "T": model.T[k].tolist(),
                "q": model.q[k].tolist(),
                "regressor_mean": model.regressor_mean[k].tolist(),
                "regressor_scale": model.regressor_scale[k].tolist(),
                "residual_covariance": model.residual_cov[k].tolist(),
                "envelope": {
                    "allowance": model.envelope_allowance[k].tolist(),
                    "covariance": model.envelope_cov[k].tolist(),
                    "d2_limit": float(model.envelope_d2_limit[k]),
                },
                **_node_method(model, k),
                "fit": {
                    "samples": fit.samples,
                    "flights": fit.flights,
                    "rank": fit.rank,
                    "condition_number": float(fit.condition_number),
                    "rms_residual": [float(v) for v in fit.rms_residual],
                    "airspeed_min_m_s": float(fit.airspeed_min_m_s),
                    "airspeed_max_m_s": float(fit.airspeed_max_m_s),
                    "mu_hat_error_mean": float(fit.mu_hat_error_mean),
                    "mu_hat_error_rms": float(fit.mu_hat_error_rms),
                },
            }
        )
    prov = model.provenance
    return {
        "format": FORMAT_NAME,
        "format_version": model.format_version,
        "model_id": model.model_id if hasattr(model, "model_id") else "",
        "measurement_set": model.measurement_set,
        "measurements": [{"name": m, "unit": unit_of(m)} for m in model.measurements],
        "outputs": [{"name": o, "unit": unit_of(o)} for o in model.outputs],
        "derived_outputs": []
        if model.regresses_alpha_fus
        else [
            {
                "name": "alpha_fus_rad",
                "unit": "rad",
                "formula": "alpha_tpp_rad + shaft_tilt_fwd_rad - a1s_rad (paper eq. 6)",
            }
        ],
        "scheduling": {
            "variable": "mu_hat = airspeed_m_s / rotor_tip_speed_m_s",
            "interpolation": "linear in mu_hat between bracketing nodes",
            "outside_nodes": "coefficients clamped to the end node, estimate flagged extrapolated",
        },
        "airframe": {
            "name": model.airframe,
            "rotor_tip_speed_m_s": float(model.tip_speed_m_s),
            "rotor_radius_m": None if model.rotor_radius_m is None else float(model.rotor_radius_m),
            "shaft_tilt_fwd_rad": float(model.shaft_tilt_fwd_rad),
        },
        "band_m_s": float(model.band_m_s),
        "envelope": {
            "statistic": ENVELOPE_STATISTIC,
            "resolution_deg": float(model.envelope_resolution_deg),
        },
        **_model_method(model),
        "identification": {
            "exclude_segments": list(prov.exclude_segments),
            "min_samples": model.min_samples,
            "max_condition": float(model.max_condition),
        },
        "nodes": nodes,
        "provenance": {
            "software": prov.software,
            "campaigns": list(prov.campaigns),
            "flights": [
                {
                    "name": f.name,
                    "sha256": f.sha256,
                    "vehicle": f.vehicle,
                    "campaign": f.campaign,
                    "samples": f.samples,
                }
                for f in prov.flights
            ],
        },
    }


def _model_method(model: ObserverModel) -> dict[str, Any]:
    """Top-level estimator and sigma keys of a format-3 file (none in format 2)."""
    if model.format_version == 2:
        return {}
    return {
        "estimator": model.estimator,
        "sigma": {
            "model": model.sigma_model,
            "statistic": SIGMA_STATISTIC
            if model.sigma_model == "heteroscedastic"
            else "sqrt(residual variance)",
        },
    }


def _node_method(model: ObserverModel, k: int) -> dict[str, Any]:
    """Per-node ridge penalties and sigma coefficients of a format-3 file (none in format 2)."""
    if model.format_version == 2:
        return {}
    return {
        "ridge_lambda": model.ridge_lambda[k].tolist(),
        "sigma": {
            "log_variance_offset": model.sigma_offset[k].tolist(),
            "log_variance_weights": model.sigma_weights[k].tolist(),
            "scale": model.sigma_scale[k].tolist(),
        },
    }


def canonical_json(content: Mapping[str, Any]) -> str:
    """Compact, key-sorted JSON text of ``content`` (the text the model id hashes)."""
    return json.dumps(content, sort_keys=True, separators=(",", ":"), allow_nan=False)


def content_id(model: ObserverModel) -> str:
    """``<measurement_set>-<first 12 hex of sha256>`` of the canonical form without ``model_id``."""
    content = to_dict(model)
    content.pop("model_id")
    digest = hashlib.sha256(canonical_json(content).encode()).hexdigest()
    return f"{model.measurement_set}-{digest[:12]}"
