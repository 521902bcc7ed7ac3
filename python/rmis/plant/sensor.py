"""The wrist force/torque sensor: white noise, slow bias drift, spikes and dropouts, all seeded.

The model is additive: ``measured = true + noise + bias(t) + spike``, with whole samples replaced
by NaN during a dropout. The bias is an Ornstein–Uhlenbeck process (a random walk when its time
constant is infinite) that starts at zero, as after taring the sensor. Defaults follow an ATI
Nano17 (SI-12-0.12): force resolution 1/320 N (≈3 mN, the issue's default noise), torque
resolution 1/64 N·mm.

Random numbers are drawn in blocks of samples (noise, drift increments, event draws and spike
directions always together), so a sample sequence depends only on the seed and the sample times,
and switching spikes or dropouts on leaves the noise and the drift of every other sample unchanged.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.signal import lfilter

from rmis._validate import integer, non_negative, number, positive

__all__ = ["ForceSensor", "SensorSpec", "sensor_spec_from_dict"]

_BLOCK = 512  # samples drawn per refill: amortises the generator calls (about 1 s at 500 Hz)


@dataclass(frozen=True)
class SensorSpec:
    """Parameters of :class:`ForceSensor`. Forces in N, torques in N·m, rates in events/s."""

    noise_std: float = 0.003  # white noise per force axis (N)
    rate_hz: float = 500.0  # sample rate; the output holds between samples
    torque_noise_std: float = 1.6e-5  # white noise per torque axis (N·m)
    bias_drift_std: float = 5e-4  # force bias diffusion (N/√s): random-walk std after 1 s
    bias_drift_tau: float = 60.0  # bias relaxation time (s); inf = a pure random walk
    torque_bias_drift_std: float = 2.6e-6  # torque bias diffusion (N·m/√s)
    spike_rate: float = 0.0  # one-sample outliers per second
    spike_magnitude: float = 1.0  # spike force magnitude (N), in a random direction
    dropout_rate: float = 0.0  # dropouts (NaN samples) starting per second
    dropout_length: int = 1  # samples per dropout

    def __post_init__(self) -> None:
        for name, value in _checked(asdict(self), "").items():
            object.__setattr__(self, name, value)

    @property
    def bias_stationary_std(self) -> float:
        """Long-run std of the force bias (N): ``bias_drift_std * sqrt(tau / 2)``; inf: a walk."""
        return self.bias_drift_std * math.sqrt(self.bias_drift_tau / 2.0)


_NON_NEGATIVE = (
    "noise_std",
    "torque_noise_std",
    "bias_drift_std",
    "torque_bias_drift_std",
    "spike_rate",
    "spike_magnitude",
    "dropout_rate",
)


def _checked(values: dict[str, Any], prefix: str, *, strict: bool = False) -> dict[str, Any]:
    """The fields of a :class:`SensorSpec` as floats (``dropout_length`` an int), checked.

    Errors name ``prefix + field`` (``""`` for a direct call, ``"sensor."`` for a spec);
    ``strict``: a spec's ``"5e-4"`` is a mistake to report, as everywhere else in a spec.
    """
    out: dict[str, Any] = {}
    for name, v in values.items():
        where = f"{prefix}{name}"
        if name == "dropout_length":
            out[name] = integer(v, where, 1)
        elif name in _NON_NEGATIVE:
            out[name] = non_negative(v, where, strict=strict)
        elif name == "bias_drift_tau" and _is_inf(v):
            out[name] = math.inf  # a pure random walk
        else:
            out[name] = positive(v, where, strict=strict)
    rate = out["rate_hz"]
    for name in ("spike_rate", "dropout_rate"):
        if out[name] > rate:
            raise ValueError(
                f"{prefix}{name}: must not exceed the sample rate ({rate} Hz), got {out[name]}/s"
            )
    return out


def _is_inf(v: Any) -> bool:
    """``v`` is +inf (a float: ``.inf`` in YAML, not the string ``"inf"``)."""
    return isinstance(v, (float, np.floating)) and v == math.inf


def sensor_spec_from_dict(d: Any, field: str = "sensor") -> SensorSpec:
    """Parse a phantom spec's ``sensor:`` mapping (``None`` gives the defaults).

    Errors name ``field.<key>``. Numbers must be numbers: rmis reads YAML 1.2 floats
    (:func:`rmis.plant.phantom.parse_yaml`), so a string ``"5e-3"`` is a mistake to report.
    """
    if d is None:
        return SensorSpec()
    if isinstance(d, SensorSpec):
        return d
    if not isinstance(d, dict):
        raise ValueError(f"{field}: must be a mapping, got {type(d).__name__}")
    known = {f.name for f in fields(SensorSpec)}
    unknown = sorted(set(d) - known)
    if unknown:
        raise ValueError(
            f"{field}: unknown field(s) {', '.join(map(str, unknown))}; "
            f"known: {', '.join(sorted(known))}"
        )
    return SensorSpec(**_checked({**asdict(SensorSpec()), **d}, f"{field}.", strict=True))


class ForceSensor:
    """A sampled 6-axis F/T sensor: ``measure(true_wrench, t)`` -> measured wrench (6,).

    ``true_wrench`` is [Fx, Fy, Fz, Tx, Ty, Tz] in the sensor frame. Sample ``n`` is taken at
    ``t = n / rate_hz``; calls between samples return the held sample, and calls that skip
    samples advance the drift through them, so the output depends on time, not on the call rate.
    """

    def __init__(
        self, spec: SensorSpec | dict[str, Any] | None = None, rng: np.random.Generator | int = 0
    ) -> None:
        self.spec = SensorSpec() if spec is None else sensor_spec_from_dict(spec)
        if isinstance(rng, np.random.Generator):
            self._rng = rng
        elif isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
            self._rng = np.random.default_rng(int(rng))
        else:
            raise ValueError(f"rng: must be a numpy Generator or an int seed, got {rng!r}")
        s = self.spec
        dt = 1.0 / s.rate_hz
        self._dt = dt
        self._noise_std = np.array([s.noise_std] * 3 + [s.torque_noise_std] * 3)
        # Exact OU discretisation over one sample: b' = a b + sigma sqrt((1 - a^2) tau / 2) n,
        # which tends to the random walk sigma sqrt(dt) n as tau -> inf.
        diffusion = np.array([s.bias_drift_std] * 3 + [s.torque_bias_drift_std] * 3)
        if math.isinf(s.bias_drift_tau):
            self._decay = 1.0
            self._drift_step = diffusion * math.sqrt(dt)
        else:
            a = math.exp(-dt / s.bias_drift_tau)
            self._decay = a
            self._drift_step = diffusion * math.sqrt(
                -math.expm1(-2.0 * dt / s.bias_drift_tau) * s.bias_drift_tau / 2.0
            )
        self._p_spike = s.spike_rate * dt
        self._p_dropout = s.dropout_rate * dt
        self.reset()

    def reset(self) -> None:
        """Tare: zero bias, no held sample. The random stream continues (it is not re-seeded)."""
        self._bias = np.zeros(6)
        self._dropout_left = 0
        self._block = np.empty((0, 6))
        self._bias_block = np.empty((0, 6))
        self._pos = 0
        self._last_n: int | None = None
        self._held = np.zeros(6)

    @property
    def bias(self) -> np.ndarray:
        """The bias (6,) of the latest sample."""
        if self._pos == 0:
            return self._bias.copy()
        return self._bias_block[self._pos - 1].copy()

    def _refill(self) -> None:
        rng = self._rng
        noise = rng.standard_normal((_BLOCK, 6))
        drift = rng.standard_normal((_BLOCK, 6))
        events = rng.random((_BLOCK, 2))
        direction = rng.standard_normal((_BLOCK, 3))
        if self._pos:
            self._bias = self._bias_block[-1]
        # The OU recursion over the block at once: b_k = a b_{k-1} + step * n_k.
        bias = lfilter(
            [1.0],
            [1.0, -self._decay],
            drift * self._drift_step,
            axis=0,
            zi=(self._decay * self._bias)[None, :],
        )[0]
        add = noise * self._noise_std + bias
        spikes = events[:, 0] < self._p_spike
        if np.any(spikes):
            d = direction[spikes]
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            add[spikes, :3] += self.spec.spike_magnitude * d
        starts = events[:, 1] < self._p_dropout
        for k in range(_BLOCK):
            if starts[k]:
                self._dropout_left = max(self._dropout_left, self.spec.dropout_length)
            if self._dropout_left:
                add[k] = np.nan
                self._dropout_left -= 1
        self._block = add
        self._bias_block = bias
        self._pos = 0

    def _advance(self, count: int) -> np.ndarray:
        """Consume ``count`` samples; return the additive term of the last one."""
        while True:
            left = len(self._block) - self._pos
            if count <= left:
                self._pos += count
                return self._block[self._pos - 1]
            count -= left
            self._pos = len(self._block)
            self._refill()

    def measure(self, true_wrench: ArrayLike, t: float) -> np.ndarray:
        """The measured wrench (6,) at time ``t`` (s); NaN in every component during a dropout."""
        w = np.asarray(true_wrench, dtype=np.float64)
        if w.shape != (6,):
            raise ValueError(f"true_wrench: must have shape (6,), got {w.shape}")
        if not np.isfinite(w).all():
            raise ValueError("true_wrench: must be finite")
        return self.sample(w, number(t, "t"))

    def sample(self, w: np.ndarray, t: float) -> np.ndarray:
        """:meth:`measure` without the argument checks, for callers whose ``w`` is a finite
        (6,) float64 array by construction (the plant's 500 Hz loop)."""
        # The small epsilon keeps t = k * dt from landing one sample short after rounding.
        n = math.floor(t * self.spec.rate_hz + 1e-6)
        if self._last_n is None:
            count = 1
        elif n < self._last_n:
            raise ValueError(f"t: must not go backwards, got sample {n} after {self._last_n}")
        else:
            count = n - self._last_n
        if count:
            self._held = w + self._advance(count)
            self._last_n = n
        return self._held.copy()
