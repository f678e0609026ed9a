"""Validation of live measurement payloads: raw bytes in, a Measurement or a precise rejection out.

The observer service (:mod:`services.observer.service`) receives untrusted bytes on
``rotorstate/<vehicle>/measurements``. :func:`validate_measurement` turns one payload into a
:class:`~services.contract.messages.Measurement`, or into a :class:`Rejection` naming the
problem; it never raises. The checks, and the first one that fails decides the kind:

===================  =========================================================================
kind                 meaning
===================  =========================================================================
``too_large``        the payload exceeds :attr:`Limits.max_payload_bytes` (it is not parsed)
``malformed_json``   not UTF-8, not JSON, or nested too deeply
``non_finite``       a field is ``NaN``, ``Infinity`` or ``-Infinity`` (literal tokens, which
                     strict JSON does not have) or a number that overflows a double (``1e999``)
``schema_violation`` not an object, a missing, extra or mistyped field, a wrong ``schema`` or
                     ``schema_version``, an invalid vehicle name (the field is named)
``wrong_vehicle``    the payload's ``vehicle`` differs from the vehicle of its key
``out_of_range``     a value outside the contract's bound (``rho_kg_m3 > 0`` ...) or outside
                     the physical range of :class:`Limits` (the field and the bound are named)
``invalid_input``    an optional field the model needs is absent or null (:attr:`Limits.required`)
===================  =========================================================================

More kinds concern the key or the model rather than the payload: ``invalid_key`` (a key
that ends in ``/measurements`` but is not ``rotorstate/<vehicle>/measurements``, see
:func:`classify_key`), ``unknown_airframe`` (the measurement names an airframe that has no
observer model) and ``airframe_mismatch`` (it names another airframe than the one model the
service runs; :mod:`services.observer.catalogue`), and ``invalid_input`` also when the model
produced a non-finite output, which an Estimate cannot carry. ``internal_error`` is reserved
for a bug caught by the service.
:data:`ERROR_KINDS` lists them all; they are the ``error`` field of the Error messages.

Physical ranges (:data:`DEFAULT_RANGES`, inclusive; SI units as the field names say):
flapping angles a0, a1s, b1s within +-30 deg; tail-rotor collective within +-45 deg; density
0.3..1.6 kg/m^3 (sea level is 1.225; 0.3 is about 15 km); airspeed 0..120 m/s (233 kn);
pressure altitude -1,000..12,000 m; outside air temperature 180..340 K; the optional data-bus
fields, when present: load factors n_x, n_y within +-3 and n_z -2..5; main-rotor controls within
+-45 deg; roll attitude within +-180 deg and pitch within +-90 deg; body rates within +-3 rad/s
(172 deg/s); seq 0..2^53 - 1 (an integer every JSON reader keeps exact). An optional field that
is absent or null is not checked (a model that needs it answers ``invalid_input``). The gross
weight is checked against the model (:func:`limits_for_model`): 0.5 times the lowest to 1.5
times the highest training weight of the model's nodes, each node's training weights taken as
mean +- 2 standard deviations of its weight regressor; a model without a weight regressor gets
1 kN..1 MN.
"""

from __future__ import annotations

import json
import math
import operator
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

from pydantic import ValidationError

from services.contract.messages import MEASUREMENT_OPTIONAL_FIELDS, Measurement
from services.observer.model import ObserverModel
from services.transport import keys

__all__ = [
    "AIRFRAME_ERROR_KINDS",
    "DEFAULT_LIMITS",
    "DEFAULT_MAX_PAYLOAD_BYTES",
    "DEFAULT_RANGES",
    "ERROR_KINDS",
    "KEY_IGNORED",
    "MAX_DETAIL_CHARS",
    "PAYLOAD_ERROR_KINDS",
    "Limits",
    "Rejection",
    "check_limits",
    "classify_key",
    "extra_limits",
    "limits_for_model",
    "too_large",
    "validate_measurement",
]

PAYLOAD_ERROR_KINDS = (
    "too_large",
    "malformed_json",
    "non_finite",
    "schema_violation",
    "wrong_vehicle",
    "out_of_range",
    "invalid_input",
)
"""Kinds :func:`validate_measurement` returns, in the order the checks run."""
AIRFRAME_ERROR_KINDS = ("unknown_airframe", "airframe_mismatch")
"""Kinds of a valid measurement that no model may answer (:mod:`services.observer.catalogue`)."""
ERROR_KINDS = (*PAYLOAD_ERROR_KINDS, *AIRFRAME_ERROR_KINDS, "invalid_key", "internal_error")
"""Every ``error`` kind the observer service publishes (see the module docstring)."""

DEFAULT_MAX_PAYLOAD_BYTES = 16384
"""Largest payload parsed [B]; a Measurement is about 250 B."""
MAX_DETAIL_CHARS = 400
"""Longest ``detail`` text of a rejection [characters]."""
MAX_SAFE_INTEGER = 2**53 - 1
"""Largest integer a JSON reader using doubles keeps exact."""

_DEG = math.pi / 180.0
DEFAULT_RANGES: Mapping[str, tuple[float, float]] = {
    "seq": (0, MAX_SAFE_INTEGER),
    "a0_rad": (-30 * _DEG, 30 * _DEG),
    "a1s_rad": (-30 * _DEG, 30 * _DEG),
    "b1s_rad": (-30 * _DEG, 30 * _DEG),
    "rho_kg_m3": (0.3, 1.6),
    "weight_n": (1.0e3, 1.0e6),
    "theta_tr_rad": (-45 * _DEG, 45 * _DEG),
    "airspeed_m_s": (0.0, 120.0),
    "altitude_m": (-1000.0, 12000.0),
    "oat_k": (180.0, 340.0),
    "n_x": (-3.0, 3.0),
    "n_y": (-3.0, 3.0),
    "n_z": (-2.0, 5.0),
    "theta0_rad": (-45 * _DEG, 45 * _DEG),
    "theta1s_rad": (-45 * _DEG, 45 * _DEG),
    "theta1c_rad": (-45 * _DEG, 45 * _DEG),
    "phi_rad": (-180 * _DEG, 180 * _DEG),
    "theta_rad": (-90 * _DEG, 90 * _DEG),
    "p_rad_s": (-3.0, 3.0),
    "q_rad_s": (-3.0, 3.0),
    "r_rad_s": (-3.0, 3.0),
}
"""Accepted range of each field, inclusive (weight: the fallback of :func:`limits_for_model`)."""

_RANGE_ERRORS = {"greater_than", "greater_than_equal", "less_than", "less_than_equal"}
_BOUND_TEXT = {"gt": "> {}", "ge": ">= {}", "lt": "< {}", "le": "<= {}"}


@dataclass(frozen=True)
class Limits:
    """What a measurement payload may be.

    Attributes:
        ranges: Field -> (low, high), inclusive, in the field's unit.
        max_payload_bytes: Largest payload parsed [B].
        required: Optional Measurement fields the model needs (an absent or null one is
            answered ``invalid_input`` naming the field).
    """

    ranges: Mapping[str, tuple[float, float]] = field(default_factory=lambda: dict(DEFAULT_RANGES))
    max_payload_bytes: int = DEFAULT_MAX_PAYLOAD_BYTES
    required: tuple[str, ...] = ()

    @cached_property
    def _fast(self) -> tuple[Any, tuple[float, ...], tuple[float, ...], Any]:
        """For :func:`_passes`: the getters of the ranged and of the required fields, the lows
        and the highs (one C call each instead of a Python loop over some 25 fields)."""
        names = tuple(self.ranges)
        return (
            fields_getter(names),
            tuple(low for low, _ in self.ranges.values()),
            tuple(high for _, high in self.ranges.values()),
            fields_getter(self.required),
        )

    def describe(self) -> dict[str, Any]:
        """JSON-able form (the model queryable's ``limits``)."""
        return {
            "max_payload_bytes": self.max_payload_bytes,
            "ranges": {name: [lo, hi] for name, (lo, hi) in self.ranges.items()},
            "required_optional_fields": list(self.required),
        }


DEFAULT_LIMITS = Limits()
"""Limits without a model (weight 1 kN..1 MN)."""


def limits_for_model(model: ObserverModel, max_payload_bytes: int = DEFAULT_MAX_PAYLOAD_BYTES) -> Limits:
    """:data:`DEFAULT_RANGES` with the weight range derived from the model (module docstring)."""
    ranges = dict(DEFAULT_RANGES)
    if "weight_n" in model.measurements:
        j = model.measurements.index("weight_n")
        mean, scale = model.regressor_mean[:, j], model.regressor_scale[:, j]
        low = float(min(mean - 2.0 * scale))
        high = float(max(mean + 2.0 * scale))
        low = max(low, float(min(mean)) * 0.25)  # a wide spread must not reach zero weight
        ranges["weight_n"] = (0.5 * low, 1.5 * high)
    required = tuple(name for name in model.required_inputs if name in MEASUREMENT_OPTIONAL_FIELDS)
    return Limits(ranges=ranges, max_payload_bytes=max_payload_bytes, required=required)


@dataclass(frozen=True)
class Rejection:
    """Why a payload was refused.

    Attributes:
        kind: One of :data:`ERROR_KINDS`.
        detail: One human-readable sentence naming the field and the problem.
        field: The offending field, if one is to blame.
        seq: The payload's ``seq`` when it could be read (a non-negative integer), else None.
    """

    kind: str
    detail: str
    field: str | None = None
    seq: int | None = None


KEY_IGNORED = "ignored"
""":func:`classify_key` result for keys the observer does not answer."""


def classify_key(key: str) -> tuple[str, str | None]:
    """What the observer does with a sample on ``key``.

    Returns:
        ``("measurement", vehicle)`` for ``rotorstate/<vehicle>/measurements``;
        ``("invalid_key", None)`` for another key ending in ``/measurements`` (the vehicle
        is unknown, the service reports it on its own errors key);
        ``(KEY_IGNORED, None)`` for anything else (truth, estimates, status, errors ...: a
        broad ``--key`` such as ``rotorstate/**`` must not make the service answer its own
        output).
    """
    parsed = keys.parse_key(key)
    if parsed is not None and parsed.kind == "measurements":
        return "measurement", parsed.name
    if parsed is None and (key == "measurements" or key.endswith("/measurements")):
        return "invalid_key", None
    return KEY_IGNORED, None


def _clip(text: str) -> str:
    return text if len(text) <= MAX_DETAIL_CHARS else text[: MAX_DETAIL_CHARS - 3] + "..."


def _field_name(loc: tuple[Any, ...]) -> str:
    return _clip(".".join(str(part) for part in loc)) if loc else ""


class _NonFinite:
    """Marker json.loads puts where the text had NaN, Infinity or -Infinity."""

    __slots__ = ("token",)

    def __init__(self, token: str) -> None:
        self.token = token


def _json_type(value: Any) -> str:
    if isinstance(value, list):
        return "array"
    if isinstance(value, str):
        return "string"
    if isinstance(value, bool):
        return "boolean"
    if value is None:
        return "null"
    return "number"


def _readable_seq(document: Mapping[str, Any]) -> int | None:
    seq = document.get("seq")
    if isinstance(seq, int) and not isinstance(seq, bool) and 0 <= seq <= MAX_SAFE_INTEGER:
        return seq
    return None


def _non_finite(document: Mapping[str, Any]) -> tuple[str, str] | None:
    """First top-level field holding a non-finite number: (field, how it was written)."""
    for name, value in document.items():
        if isinstance(value, _NonFinite):
            return str(name), value.token
        if isinstance(value, float) and not math.isfinite(value):
            return str(name), "a number beyond the double range"
    return None


def _from_pydantic(exc: ValidationError, seq: int | None) -> Rejection:
    """The rejection for pydantic's errors: schema problems first, then range problems."""
    errors = exc.errors(include_url=False, include_input=False)
    schema = [e for e in errors if e["type"] not in _RANGE_ERRORS and e["type"] != "finite_number"]
    chosen = schema or errors
    first = chosen[0]
    ctx = first.get("ctx") or {}
    name = _field_name(tuple(first.get("loc", ()))) or str(ctx.get("field", ""))
    more = f" (and {len(errors) - 1} more problems)" if len(errors) > 1 else ""
    if first["type"] == "finite_number":
        return Rejection("non_finite", _clip(f"field {name!r} is not a finite number{more}"), name, seq)
    if first["type"] in _RANGE_ERRORS:
        bound = next((_BOUND_TEXT[k].format(v) for k, v in ctx.items() if k in _BOUND_TEXT), "in range")
        detail = f"field {name!r} is out of range: the contract requires {bound}{more}"
        return Rejection("out_of_range", _clip(detail), name, seq)
    if first["type"] == "json_invalid":
        return Rejection("malformed_json", _clip(f"payload is not valid JSON: {first['msg']}"), None, seq)
    where = f"field {name!r}" if name else "message"
    return Rejection("schema_violation", _clip(f"{where}: {first['msg']}{more}"), name or None, seq)


def _classify(payload: bytes, exc: ValidationError) -> Rejection:
    """Explain a payload pydantic refused, reading it again with the standard JSON parser."""
    try:
        text = payload.decode("utf-8")
    except UnicodeDecodeError as err:
        return Rejection("malformed_json", f"payload is not UTF-8 text (invalid byte at offset {err.start})")
    try:
        document = json.loads(text, parse_constant=_NonFinite)
    except RecursionError:
        return Rejection("malformed_json", "payload is not valid JSON: nested too deeply")
    except ValueError as err:
        return Rejection("malformed_json", _clip(f"payload is not valid JSON: {err}"))
    if not isinstance(document, dict):
        detail = f"payload is a JSON {_json_type(document)}, expected an object (a rotorstate.Measurement)"
        return Rejection("schema_violation", detail)
    seq = _readable_seq(document)
    bad = _non_finite(document)
    if bad is not None:
        name, token = bad
        return Rejection("non_finite", _clip(f"field {name!r} is {token}, not a finite number"), name, seq)
    return _from_pydantic(exc, seq)


def too_large(size: int, limits: Limits) -> Rejection:
    """The rejection of a payload of ``size`` bytes over :attr:`Limits.max_payload_bytes`."""
    return Rejection(
        "too_large", f"payload of {size} bytes exceeds the limit of {limits.max_payload_bytes} bytes"
    )


def fields_getter(names: Sequence[str]) -> Callable[[Mapping[str, Any]], tuple[Any, ...]]:
    """``mapping -> tuple(mapping[name] for name in names)``, as one C call (an itemgetter of
    one key gives the item alone, so it is wrapped; none gives the empty tuple)."""
    if len(names) > 1:
        return operator.itemgetter(*names)
    if names:
        one = operator.itemgetter(names[0])
        return lambda fields: (one(fields),)
    return lambda fields: ()


def _passes(measurement: Measurement, limits: Limits) -> bool:
    """True when the measurement is within ``limits`` (ranges and required fields), checked in
    C calls; False when it is not or may not be (an unmeasured field among the ranged ones, a
    NaN): then :func:`_check_ranges` and :func:`_check_required` say which (or that it is)."""
    ranged, lows, highs, required = limits._fast
    fields = measurement.__dict__
    values = ranged(fields)
    if None in values or None in required(fields):
        return False
    return all(map(operator.le, lows, values)) and all(map(operator.le, values, highs))


def _check_ranges(measurement: Measurement, limits: Limits) -> Rejection | None:
    fields = measurement.__dict__  # pydantic keeps the field values there
    for name, (low, high) in limits.ranges.items():
        value = fields[name]
        if value is not None and not low <= value <= high:
            degrees = ""
            if name.endswith("_rad"):
                degrees = (
                    f" ({math.degrees(value):.6g} deg; accepted "
                    f"{math.degrees(low):g}..{math.degrees(high):g} deg)"
                )
            detail = f"field {name!r} = {value!r} is outside the accepted range [{low!r}, {high!r}]{degrees}"
            seq = measurement.seq if measurement.seq <= MAX_SAFE_INTEGER else None
            return Rejection("out_of_range", _clip(detail), name, seq)
    return None


def _check_required(measurement: Measurement, limits: Limits) -> Rejection | None:
    fields = measurement.__dict__
    for name in limits.required:
        if fields[name] is None:
            detail = f"field {name!r} is absent or null (not measured), but the observer model needs it"
            seq = measurement.seq if measurement.seq <= MAX_SAFE_INTEGER else None
            return Rejection("invalid_input", detail, name, seq)
    return None


def extra_limits(limits: Limits, checked: Limits) -> Limits | None:
    """What ``limits`` (a model's) ask beyond the ``checked`` ones that a measurement already
    passed in :func:`validate_measurement`: the ranges that differ and the fields required in
    addition (None: nothing). Passing ``checked``, then these (:func:`check_limits`), is
    passing ``limits`` (when both fail, the field named may be another one)."""
    ranges = {n: r for n, r in limits.ranges.items() if checked.ranges.get(n) != r}
    required = tuple(n for n in limits.required if n not in checked.required)
    if not ranges and not required:
        return None
    return Limits(ranges=ranges, max_payload_bytes=limits.max_payload_bytes, required=required)


def check_limits(measurement: Measurement, limits: Limits) -> Rejection | None:
    """The rejection of a validated measurement outside ``limits`` (ranges, then required
    fields), or None."""
    if _passes(measurement, limits):
        return None
    return _check_ranges(measurement, limits) or _check_required(measurement, limits)


def validate_measurement(
    payload: bytes | bytearray | memoryview | str,
    key_vehicle: str | None = None,
    limits: Limits = DEFAULT_LIMITS,
) -> Measurement | Rejection:
    """Turn a raw payload into a Measurement, or a :class:`Rejection`; never raises.

    Args:
        payload: The sample's bytes (a str is encoded as UTF-8).
        key_vehicle: Vehicle named by the key the payload came on (None: not checked).
        limits: Size limit and physical ranges.

    Returns:
        The validated Measurement, or the rejection of the first check that failed (order
        of :data:`PAYLOAD_ERROR_KINDS`; see the module docstring).
    """
    try:
        data = payload.encode("utf-8", "surrogatepass") if isinstance(payload, str) else bytes(payload)
        if len(data) > limits.max_payload_bytes:
            return too_large(len(data), limits)
        try:
            measurement = Measurement.model_validate_json(data)
        except ValidationError as exc:
            return _classify(data, exc)
        if key_vehicle is not None and measurement.vehicle != key_vehicle:
            detail = f"payload vehicle {measurement.vehicle!r} differs from the key's vehicle {key_vehicle!r}"
            return Rejection("wrong_vehicle", detail, "vehicle", measurement.seq)
        return check_limits(measurement, limits) or measurement
    except Exception as exc:  # a bug here must not take the service down
        return Rejection("internal_error", _clip(f"validation failed: {type(exc).__name__}: {exc}"))
