"""One sample through the observer: the live service's fast path.

:func:`services.observer.runtime.observe` is vectorised: whatever the number of samples N, one
call makes about 60 numpy calls, so a single sample costs about as much as a few hundred. The
live observer mostly answers samples one at a time (one vehicle at 1 kHz, or each vehicle's
50 Hz sample on its own), where those calls were most of its latency (docs/benchmarks.md,
"Observer service"). :func:`observe_one` picks the model's inputs out of a sample's fields
and hands them to one call of the compiled kernel :func:`services.observer.compiled.estimate`,
which checks them, derives the regressors and estimates: the same formulas from the same
tables, summed in another order, so the outputs and sigmas agree with ``observe`` to rounding
(tested at 1e-12 on every kind of model).

The kernel is loaded by :func:`prepare` (importing numba and loading the machine code take
about a second, compiling it once per machine a few seconds): the service starts it in the
background (:func:`prepare_in_background`) as it starts answering, and until a model is
prepared :func:`observe_one` gives ``None`` for its samples (and prepares it, should nobody
have), so the caller answers with ``observe``: a restarting observer answers at once, a little
slower for its first second. :func:`kernel_state` says where the kernel is. The kernel costs
the process about 120 MB (numba and LLVM); ``ROTORSTATE_OBSERVER_BACKEND=numpy`` does without
it (every sample answered by ``observe``).

It answers only the ordinary case: a sample with an invalid input (non-finite, negative
airspeed, non-positive density or weight), an absurd magnitude (a standardised regressor beyond
:data:`~services.observer.compiled.MAGNITUDE`) or any non-finite result gives ``None`` too, and
the caller hands it to ``observe``, which flags it and says what is wrong.
"""

from __future__ import annotations

import logging
import os
import threading
from collections.abc import Callable, Iterable, Mapping
from typing import Any, NamedTuple

import numpy as np

from services.contract.messages import ESTIMATE_FLAGS
from services.observer.model import ObserverModel
from services.observer.validation import fields_getter

__all__ = ["OneEstimate", "kernel_state", "observe_one", "prepare", "prepare_in_background"]

logger = logging.getLogger(__name__)

BACKEND_ENV = "ROTORSTATE_OBSERVER_BACKEND"
"""Environment variable: ``numba`` (default) or ``numpy`` (no compiled kernel: every sample is
answered by ``observe``, and the process spares the about 120 MB that numba and LLVM take)."""

_kernel: Callable[..., int] | None = None
""":func:`services.observer.compiled.estimate` once :func:`prepare` has loaded it."""
_state = "not loaded"
_lock = threading.Lock()  # held while the kernel loads or a model is prepared (seconds)
_pending_lock = threading.Lock()  # held only to update _pending (the worker takes it)
_pending: set[int] = set()  # ids of the models being prepared in the background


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


class _Plan(NamedTuple):
    """How :func:`observe_one` reads a model's inputs, and the model's packed tables."""

    read_inputs: Callable[[Mapping[str, float]], tuple[float | None, ...]]  # the model's inputs
    packed: Any  # services.observer.compiled.Packed
    names: tuple[str, ...]  # the estimated values, in the order of the Estimate message
    flags: dict[tuple[bool, bool], tuple[str, ...]]  # (extrapolated, off_envelope) -> flags


def _make_plan(model: ObserverModel) -> _Plan:
    """The model's :class:`_Plan`, with its packed tables (imports the kernel's module)."""
    from services.observer.compiled import pack

    flags: dict[tuple[bool, bool], tuple[str, ...]] = {}
    for extrapolated in (False, True):
        for off_envelope in (False, True):
            on = (extrapolated, off_envelope, False)
            flags[extrapolated, off_envelope] = tuple(
                name for name, flag in zip(ESTIMATE_FLAGS, on, strict=True) if flag
            )
    packed = pack(model)
    return _Plan(fields_getter(model.required_inputs), packed, packed.names, flags)


def kernel_state() -> str:
    """``"compiled"`` (loaded), ``"loading"``, ``"not loaded"`` (yet), ``"off"``
    (:data:`BACKEND_ENV` is ``numpy``) or ``"unavailable: <why>"``."""
    return _state


def _given_up() -> bool:
    """The kernel will not load in this process (``off`` or ``unavailable``): nothing to prepare."""
    return _state == "off" or _state.startswith("unavailable")


def prepare(models: Iterable[ObserverModel]) -> bool:
    """Make :func:`observe_one` answer for ``models``: load the compiled kernel (import numba,
    load or compile its machine code) and each model's tables, and call the kernel once per
    model (numba specialises on the number of regressors, so no live sample pays a compile or
    a cache load). True when it answers from now on. Never raises: a kernel that cannot load is
    logged once and leaves every sample to ``observe``. Thread-safe."""
    global _kernel, _state
    models = list(models)
    with _lock:
        if _given_up():
            return False
        if os.environ.get(BACKEND_ENV, "numba") == "numpy":
            _state = "off"
            logger.info("%s=numpy: the observer answers every sample with observe", BACKEND_ENV)
            return False
        try:
            if _kernel is None:
                _state = "loading"
                from services.observer import compiled

                kernel = compiled.estimate
            else:
                kernel = _kernel
            for model in models:
                _warm(kernel, model)
            _kernel = kernel
            _state = "compiled"
        except Exception as exc:  # numba missing or broken, a cache that can neither load nor compile
            _state = f"unavailable: {type(exc).__name__}: {exc}"[:200]
            logger.warning("the observer's compiled kernel is unavailable (%s); observe answers", _state)
            return False
        finally:
            with _pending_lock:
                _pending.difference_update(id(model) for model in models)
    return True


def prepare_in_background(models: Iterable[ObserverModel]) -> None:
    """:func:`prepare` in a daemon thread (once per model), so the caller keeps answering:
    until it is done, :func:`observe_one` gives None for these models. Never waits for a
    preparation under way (the service's worker calls it)."""
    with _pending_lock:
        todo = [model for model in models if id(model) not in _pending]
        if not todo or _given_up():
            return
        _pending.update(id(model) for model in todo)
    threading.Thread(target=prepare, args=(todo,), name="observer-kernel", daemon=True).start()


def _warm(kernel: Callable[..., int], model: ObserverModel) -> None:
    """Build the model's plan and call the kernel once on it (see :func:`prepare`)."""
    if "_single_plan" in model.__dict__:
        return
    plan = _make_plan(model)
    p = plan.packed
    raw = (1.0,) * len(model.required_inputs)
    kernel(raw, p.layout, p.regressors, p.order, p.node_mu, p.tables, p.spec, np.empty(2 * len(p.names) + 2))
    object.__setattr__(model, "_single_plan", plan)


def observe_one(model: ObserverModel, sample: Mapping[str, float]) -> OneEstimate | None:
    """The estimates of one sample, as :func:`~services.observer.runtime.observe` gives them.

    Args:
        model: The observer model.
        sample: Measurement field name -> value (a Measurement's fields; extra keys ignored).

    Returns:
        The estimates, or None when the sample needs ``observe`` (the kernel not loaded yet,
        an invalid input, or a non-finite result).

    Raises:
        KeyError: A required input is missing.
    """
    kernel = _kernel
    plan = model.__dict__.get("_single_plan")
    if kernel is None or plan is None:  # not prepared yet: prepare it, observe answers meanwhile
        prepare_in_background((model,))
        return None
    raw = plan.read_inputs(sample)
    if None in raw:  # an optional field left out
        return None
    p = plan.packed
    names = plan.names
    n = len(names)
    out = np.empty(2 * n + 2)
    if kernel(tuple(map(float, raw)), p.layout, p.regressors, p.order, p.node_mu, p.tables, p.spec, out):
        return None
    result = out.tolist()
    values = dict(zip(names, result[:n], strict=True))
    sigma = dict(zip(names, result[n : 2 * n], strict=True))
    return OneEstimate(values, sigma, plan.flags[result[-1] > 0.0, result[-2] > 0.0])
