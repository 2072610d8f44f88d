"""Sampled orientation trajectories, their verification and streaming.

A :class:`Trajectory` holds samples at a fixed control rate: times, unit
quaternions (sign-continuous), and world-frame angular velocity, acceleration
and jerk. It is what :meth:`trajgen.Timing.sample` returns and what a
streamer plays; :meth:`Trajectory.verify` checks it against
:class:`~trajgen.limits.Limits` three ways (analytic values, finite differences
of the samples at the control rate, and finite differences of a resampling at a
multiple of that rate).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from trajgen import quaternion as quat
from trajgen.limits import QUANTITIES, Limits, Quantity
from trajgen.validate import real_array, real_number, shown

__all__ = [
    "LimitCheck",
    "Method",
    "Sample",
    "TimingSource",
    "Trajectory",
    "TrajectorySource",
    "VerificationReport",
]

FloatArray = NDArray[np.float64]
Method = Literal["analytic", "finite_difference", "oversampled"]

#: Latest stream time (s) :meth:`Trajectory.stop_from` plans a stop from: beyond it the
#: times lose the precision a stop needs (and no stream runs that long).
MAX_STOP_TIME = 1e8

#: Relative slack allowed by :meth:`Trajectory.verify` for round-off.
VERIFY_TOLERANCE = 1e-9


class TrajectorySource(Protocol):
    """Anything that evaluates a continuous-time trajectory (e.g. a Timing)."""

    def evaluate(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(quat_xyzw (M, 4), omega (M, 3), alpha (M, 3), jerk (M, 3))`` at times t."""
        ...

    def orientations(self, t: ArrayLike) -> FloatArray:
        """``quat_xyzw (M, 4)`` at times t (what :meth:`evaluate` gives first, cheaper)."""
        ...


class TimingSource(TrajectorySource, Protocol):
    """A continuous-time source that can also plan a stop on its path (e.g. a Timing).

    :meth:`Trajectory.stop_from` delegates to it; the stop planner depends on
    :class:`Trajectory`, never the reverse.
    """

    def stop_from(
        self, trajectory: Trajectory, index: int, limits: Limits, *, margin: float | None = None
    ) -> Trajectory:
        """Brake along the path to rest from sample ``index`` of ``trajectory``."""
        ...


# ========================================================================= records


@dataclass(frozen=True, eq=False)
class Sample:
    """One streamed sample.

    Attributes
    ----------
    index : int
        Sample number (keeps counting across loops in :meth:`Trajectory.iter_loop`).
    t : float
        Seconds.
    quat_xyzw : ndarray, shape (4,)
        Unit quaternion, sign-continuous with the previous sample.
    angular_velocity : ndarray, shape (3,)
        rad/s, world frame.
    angular_acceleration : ndarray, shape (3,)
        rad/s^2, world frame.
    position : ndarray, shape (3,), or None
        Tool position (m) for an arm when the sample moves it (a position lead-in, see
        :mod:`trajgen.timing.pose`); None: the plan's fixed tool position.
    """

    index: int
    t: float
    quat_xyzw: FloatArray
    angular_velocity: FloatArray
    angular_acceleration: FloatArray
    position: FloatArray | None = None


@dataclass(frozen=True)
class LimitCheck:
    """Peak of one limited quantity measured one way.

    Attributes
    ----------
    quantity : {"angular_velocity", "angular_acceleration", "angular_jerk"}
    method : {"analytic", "finite_difference", "oversampled"}
        ``analytic``: the stored values at the samples; ``finite_difference``:
        differences of the sampled orientations at the control rate;
        ``oversampled``: differences of orientations resampled at
        ``oversample`` times the control rate (needs the trajectory's source).
    limit : float
        The limit (rad/s, rad/s^2 or rad/s^3).
    peak : float
        Largest norm (or largest component for per-axis limits).
    ratio : float
        ``peak / limit``; above 1 is a violation.
    time : float
        Seconds, where the peak occurs.
    index : int
        The trajectory sample at or just before ``time``.
    rate : float
        Sampling rate (Hz) the check ran at.
    """

    quantity: Quantity
    method: Method
    limit: float
    peak: float
    ratio: float
    time: float
    index: int
    rate: float


@dataclass(frozen=True)
class VerificationReport:
    """Result of :meth:`Trajectory.verify`.

    Attributes
    ----------
    limits : Limits
    checks : tuple of LimitCheck
        One per limited quantity and method.
    measured_jerk : float
        Peak angular jerk from finite differences at the control rate (rad/s^3),
        reported whether or not the jerk is limited.
    tolerance : float
        Relative slack allowed for round-off.
    """

    limits: Limits
    checks: tuple[LimitCheck, ...]
    measured_jerk: float
    tolerance: float = VERIFY_TOLERANCE
    ok: bool = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "ok", all(c.ratio <= 1.0 + self.tolerance for c in self.checks))

    @property
    def worst(self) -> LimitCheck:
        """The check with the largest ratio."""
        return max(self.checks, key=lambda c: c.ratio)

    def ratio(self, quantity: Quantity, method: Method | None = None) -> float:
        """Largest ratio for ``quantity`` (over all methods unless ``method`` is given)."""
        r = [c.ratio for c in self.checks if c.quantity == quantity and method in (None, c.method)]
        if not r:
            raise KeyError(f"no check for {quantity!r} with method {method!r}")
        return max(r)

    def violations(self) -> tuple[LimitCheck, ...]:
        """Checks whose ratio exceeds ``1 + tolerance``."""
        return tuple(c for c in self.checks if c.ratio > 1.0 + self.tolerance)

    def __str__(self) -> str:
        lines = [f"{'quantity':22} {'method':18} {'peak':>12} {'limit':>10} {'ratio':>8}  at"]
        for c in self.checks:
            lines.append(
                f"{c.quantity:22} {c.method:18} {c.peak:12.6g} {c.limit:10.4g} "
                f"{c.ratio:8.5f}  t={c.time:.4f} s (sample {c.index})"
            )
        lines.append(f"measured jerk (finite differences): {self.measured_jerk:.6g} rad/s^3")
        lines.append("ok" if self.ok else "VIOLATED")
        return "\n".join(lines)


# ====================================================================== validation


def _vectors(name: str, value: ArrayLike, m: int) -> FloatArray:
    try:
        arr = np.array(real_array(value, name), dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be an (M, 3) array of real numbers ({exc})") from None
    if arr.shape != (m, 3):
        raise ValueError(f"{name} must have shape ({m}, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        i = int(np.flatnonzero(~np.all(np.isfinite(arr), axis=1))[0])
        raise ValueError(f"{name}[{i}] = {arr[i].tolist()} is not finite")
    arr.setflags(write=False)
    return arr


def _frozen(a: FloatArray) -> FloatArray:
    out = np.array(a, dtype=np.float64)
    out.setflags(write=False)
    return out


# ================================================================ finite differences


#: Samples per block when finite differences are taken over a long trajectory: peak
#: memory stays a few tens of MB however long it is.
_FD_CHUNK = 65536


def _fd_peaks(
    fetch: Callable[[NDArray[np.intp]], FloatArray],
    n: int,
    rate: float,
    closed: bool,
    limits: Limits,
    wanted: tuple[Quantity, ...] = QUANTITIES,
) -> dict[Quantity, tuple[float, float]]:
    """Peak finite-difference magnitudes of ``n`` orientation samples, block by block.

    Velocity ``w_k = 2 log(q_{k+1} q_k^-1) rate`` (:func:`trajgen.quaternion.step_logs`),
    acceleration and jerk its first and second differences; computed over blocks of
    :data:`_FD_CHUNK` samples that overlap by the stencil's width, so that memory does not
    grow with ``n`` (the peaks do not depend on the block size).

    Parameters
    ----------
    fetch : callable
        ``fetch(indices)`` returns the orientations of those sample indices, shape (k, 4)
        (indices are in ``[0, n)``).
    n : int
        Number of samples (>= 2).
    rate : float
        Samples per second.
    closed : bool
        The samples wrap around (sample ``n`` is sample 0).
    limits : Limits
        How a vector's size is measured (norm or per axis).
    wanted : tuple of str
        The quantities to measure (the others are reported as ``(-1.0, 0.0)``).

    Returns
    -------
    dict
        Per quantity, ``(peak, offset)``: the largest magnitude and its time in units of the
        sample spacing; ``(-1.0, 0.0)`` if there is none.
    """
    best: dict[Quantity, tuple[float, float]] = {q: (-1.0, 0.0) for q in QUANTITIES}
    n_w = n if closed else n - 1
    # valid index ranges of each difference (k: index of the difference's first sample)
    valid = {
        "angular_velocity": (0, n_w, 0.5),
        "angular_acceleration": (0, n, 0.0) if closed else (1, n - 1, 0.0),
        "angular_jerk": (0, n, 0.5) if closed else (1, n - 2, 0.5),
    }
    per_axis = limits.per_axis

    def keep(qn: Quantity, rows: FloatArray, first: int) -> None:
        # rows: (3, k) components; the size is compared squared (norms), rooted once
        lo, hi, half = valid[qn]
        a, b = max(lo - first, 0), min(hi - first, rows.shape[1])
        if b <= a:
            return
        x, y, z = rows[0, a:b], rows[1, a:b], rows[2, a:b]
        if per_axis:
            mag = np.maximum(np.maximum(np.abs(x), np.abs(y)), np.abs(z))
        else:
            mag = x * x + y * y + z * z
        i = int(np.argmax(mag))
        peak = float(mag[i]) if per_axis else math.sqrt(float(mag[i]))
        if peak > best[qn][0]:
            best[qn] = (peak, first + a + i + half)

    need_a = "angular_acceleration" in wanted or "angular_jerk" in wanted
    for lo in range(0, n_w, _FD_CHUNK):
        hi = min(lo + _FD_CHUNK, n_w)
        idx = np.arange(lo - 1, hi + 2)
        idx = idx % n if closed else np.clip(idx, 0, n - 1)
        q = fetch(idx)
        w = quat.step_logs(q).T * (2.0 * rate)  # (3, k): w_k, k = lo-1 .. hi
        if "angular_velocity" in wanted:
            keep("angular_velocity", w[:, 1:-1], lo)
        if not need_a:
            continue
        a = (w[:, 1:] - w[:, :-1]) * rate  # a_k = (w_k - w_{k-1}) rate, k = lo .. hi
        if "angular_acceleration" in wanted:
            keep("angular_acceleration", a[:, :-1], lo)
        if "angular_jerk" in wanted:
            j = (a[:, 1:] - a[:, :-1]) * rate  # j_k = (a_{k+1} - a_k) rate, k = lo .. hi-1
            keep("angular_jerk", j, lo)
    return best


# ====================================================================== trajectory


class Trajectory:
    """Orientation samples at a fixed control rate (immutable).

    Parameters
    ----------
    t : array_like, shape (M,)
        Sample times, seconds, evenly spaced by ``1 / rate``.
    quat_xyzw : array_like, shape (M, 4)
        Orientations, scalar-last; normalised and made sign-continuous.
    angular_velocity, angular_acceleration : array_like, shape (M, 3)
        World frame, rad/s and rad/s^2.
    angular_jerk : array_like, shape (M, 3), optional
        World frame, rad/s^3; estimated from ``angular_acceleration`` by central
        differences when omitted.
    rate : float, optional
        Samples per second; inferred from ``t`` when omitted.
    closed : bool
        A loop: after the last sample the first one follows (one period is
        ``M / rate``, the first sample is not repeated at the end).
    s : array_like, shape (M,), optional
        Path parameter of each sample.
    source : TrajectorySource, optional
        Continuous-time evaluator the samples came from (used by
        :meth:`verify` to resample). Trajectories read back from files have none.
    timing : TimingSource, optional
        The timing the samples came from (a :class:`~trajgen.Timing`; needed by
        :meth:`stop_from` and ``lead_in``).

    Raises
    ------
    ValueError, TypeError
        Mismatched shapes, non-finite values, uneven or non-increasing times.
    """

    __slots__ = (
        "_alpha",
        "_closed",
        "_fd",
        "_jerk",
        "_omega",
        "_q",
        "_rate",
        "_ready",
        "_reports",
        "_s",
        "_source",
        "_t",
        "_timing",
    )

    _t: FloatArray
    _q: FloatArray
    _omega: FloatArray
    _alpha: FloatArray
    _jerk: FloatArray
    _s: FloatArray | None
    _rate: float
    _closed: bool
    _source: TrajectorySource | None
    _timing: TimingSource | None

    def __init__(
        self,
        t: ArrayLike,
        quat_xyzw: ArrayLike,
        angular_velocity: ArrayLike,
        angular_acceleration: ArrayLike,
        angular_jerk: ArrayLike | None = None,
        rate: float | None = None,
        closed: bool = False,
        *,
        s: ArrayLike | None = None,
        source: TrajectorySource | None = None,
        timing: TimingSource | None = None,
    ) -> None:
        try:
            tt = np.array(real_array(t, "t"), dtype=np.float64).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"t must be a 1-D array of real times ({exc})") from None
        m = len(tt)
        if m < 1:
            raise ValueError("a trajectory needs at least one sample")
        if not np.all(np.isfinite(tt)):
            raise ValueError("t must be finite")
        if not isinstance(closed, (bool, np.bool_)):
            raise TypeError(f"closed must be True or False, got {closed!r}")
        steps = np.diff(tt)
        if np.any(steps <= 0):
            i = int(np.flatnonzero(steps <= 0)[0])
            raise ValueError(
                f"t must be strictly increasing: t[{i}] = {tt[i]}, t[{i + 1}] = {tt[i + 1]}"
            )
        if rate is None:
            if m < 2:
                raise ValueError("rate is needed for a single-sample trajectory")
            rate = 1.0 / float(np.mean(steps))
        rate_f = real_number(rate, "rate", low=0.0, low_open=True, unit="Hz")
        if m > 1 and np.max(np.abs(steps * rate_f - 1.0)) > 1e-6:
            i = int(np.argmax(np.abs(steps * rate_f - 1.0)))
            raise ValueError(
                f"samples must be evenly spaced at 1/rate = {1.0 / rate_f:.9g} s; "
                f"t[{i + 1}] - t[{i}] = {steps[i]:.9g} s"
            )
        q = quat.normalize_xyzw(quat_xyzw, name="sample")
        if len(q) != m:
            raise ValueError(f"quat_xyzw must have {m} rows (one per time), got {len(q)}")
        self._t = _frozen(tt)
        self._q = _frozen(quat.align_signs(q))
        self._omega = _vectors("angular_velocity", angular_velocity, m)
        self._alpha = _vectors("angular_acceleration", angular_acceleration, m)
        if angular_jerk is None:
            jerk: FloatArray
            if m == 1:
                jerk = np.zeros((1, 3))
            elif closed:
                a = self._alpha
                jerk = (np.roll(a, -1, axis=0) - np.roll(a, 1, axis=0)) * (rate_f / 2.0)
            else:
                jerk = np.gradient(self._alpha, 1.0 / rate_f, axis=0)
            self._jerk = _frozen(jerk)
        else:
            self._jerk = _vectors("angular_jerk", angular_jerk, m)
        if s is None:
            self._s = None
        else:
            sa = np.array(s, dtype=np.float64).reshape(-1)
            if sa.shape != (m,):
                raise ValueError(f"s must have shape ({m},), got {sa.shape}")
            self._s = _frozen(sa)
        self._rate = rate_f
        self._closed = bool(closed)
        self._source = source
        self._timing = timing
        # finite-difference peaks, keyed (per-axis measure, oversampling; 0: the samples
        # themselves): verify is called at least twice on a plan's samples, in retime and by
        # the caller, and the samples and the source are immutable
        self._fd: dict[tuple[object, ...], dict[Quantity, tuple[float, float]]] = {}
        # verification reports by (limits, oversample, tolerance): the samples are immutable,
        # and a plan is verified by retime's pass and again by its caller
        self._reports: dict[tuple[Limits, int | None, float], VerificationReport] = {}
        self._ready = True

    @classmethod
    def from_arrays(
        cls,
        t: ArrayLike,
        quat_xyzw: ArrayLike,
        angular_velocity: ArrayLike,
        angular_acceleration: ArrayLike,
        angular_jerk: ArrayLike | None = None,
        *,
        rate: float | None = None,
        closed: bool = False,
        s: ArrayLike | None = None,
    ) -> Trajectory:
        """A trajectory from plain arrays (e.g. read back from a file).

        Same validation as the constructor; it has no source or timing, so
        :meth:`verify` checks the analytic values and the finite differences at
        the control rate only, and :meth:`stop_from` / ``lead_in`` are refused.
        """
        return cls(
            t, quat_xyzw, angular_velocity, angular_acceleration, angular_jerk, rate, closed, s=s
        )

    def __setattr__(self, name: str, value: object) -> None:
        if hasattr(self, "_ready"):
            raise AttributeError(f"{type(self).__name__} is immutable")
        object.__setattr__(self, name, value)

    def __getstate__(self) -> dict[str, object]:
        """Pickling (a live planner sends plans between processes): the slots."""
        state = {name: getattr(self, name) for name in self.__slots__ if hasattr(self, name)}
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        for name, value in state.items():
            object.__setattr__(self, name, value)

    # ---------------------------------------------------------------- attributes
    @property
    def t(self) -> FloatArray:
        """Sample times (s), shape (M,)."""
        return self._t

    @property
    def quat_xyzw(self) -> FloatArray:
        """Unit quaternions (x, y, z, w), sign-continuous, shape (M, 4)."""
        return self._q

    @property
    def rotations(self) -> Rotation:
        """The orientations as one scipy Rotation of M rotations."""
        return Rotation.from_quat(self._q)

    @property
    def angular_velocity(self) -> FloatArray:
        """World-frame angular velocity (rad/s), shape (M, 3)."""
        return self._omega

    @property
    def angular_acceleration(self) -> FloatArray:
        """World-frame angular acceleration (rad/s^2), shape (M, 3)."""
        return self._alpha

    @property
    def angular_jerk(self) -> FloatArray:
        """World-frame angular jerk (rad/s^3), shape (M, 3)."""
        return self._jerk

    @property
    def s(self) -> FloatArray | None:
        """Path parameter of each sample, shape (M,), if known."""
        return self._s

    @property
    def rate(self) -> float:
        """Samples per second."""
        return self._rate

    @property
    def dt(self) -> float:
        """Sample spacing ``1 / rate`` (s)."""
        return 1.0 / self._rate

    @property
    def closed(self) -> bool:
        """Whether the samples form a loop (the first sample follows the last)."""
        return self._closed

    @property
    def period(self) -> float | None:
        """Loop period ``M / rate`` (s) of a closed trajectory, else ``None``."""
        return len(self._t) / self._rate if self._closed else None

    @property
    def duration(self) -> float:
        """Seconds: the period of a loop, ``t[-1] - t[0]`` otherwise."""
        if self._closed:
            return len(self._t) / self._rate
        return float(self._t[-1] - self._t[0])

    @property
    def source(self) -> TrajectorySource | None:
        """The continuous-time evaluator behind the samples, if any."""
        return self._source

    @property
    def timing(self) -> TimingSource | None:
        """The Timing the samples came from, if any."""
        return self._timing

    def __len__(self) -> int:
        return len(self._t)

    def __repr__(self) -> str:
        kind = "closed" if self._closed else "open"
        return (
            f"Trajectory({len(self)} samples at {self._rate:g} Hz, {kind}, "
            f"duration={self.duration:.6g} s)"
        )

    # ----------------------------------------------------------------- streaming
    def _sample(self, k: int, index: int, t: float, sign: float) -> Sample:
        q = self._q[k] * sign if sign < 0 else self._q[k]
        q.setflags(write=False)
        return Sample(index, t, q, self._omega[k], self._alpha[k])

    def __iter__(self) -> Iterator[Sample]:
        for k in range(len(self._t)):
            yield self._sample(k, k, float(self._t[k]), 1.0)

    def iter_loop(self, loops: int | None = None) -> Iterator[Sample]:
        """Play a closed trajectory repeatedly.

        Times and indices keep counting (``t = t_k + n * period``); quaternion
        signs are flipped per loop where needed so the stream stays
        sign-continuous across the seam.

        Parameters
        ----------
        loops : int, optional
            Number of loops; ``None`` loops forever.

        Raises
        ------
        ValueError
            For an open trajectory (it does not end where it starts) or a
            negative ``loops``.
        """
        if not self._closed:
            raise ValueError("iter_loop needs a closed trajectory; this one is open")
        if loops is not None:
            if isinstance(loops, (bool, np.bool_)) or not isinstance(loops, numbers.Integral):
                raise TypeError(f"loops must be an int or None, got {loops!r}")
            if loops < 0:
                raise ValueError(f"loops must be >= 0, got {loops}")
        m = len(self._t)
        period = m / self._rate
        seam = float(np.dot(self._q[-1], self._q[0]))
        flip = -1.0 if seam < 0 else 1.0
        return self._loop(loops, m, period, flip)

    def _loop(self, loops: int | None, m: int, period: float, flip: float) -> Iterator[Sample]:
        n = 0
        sign = 1.0
        while loops is None or n < loops:
            base = n * period
            for k in range(m):
                yield self._sample(k, n * m + k, float(self._t[k]) + base, sign)
            sign *= flip
            n += 1

    # -------------------------------------------------------------- verification
    def verify(
        self,
        limits: Limits,
        *,
        oversample: int | None = 10,
        tolerance: float = VERIFY_TOLERANCE,
    ) -> VerificationReport:
        """Check the samples against ``limits``.

        Parameters
        ----------
        limits : Limits
        oversample : int or None
            Resample the source at this multiple of the rate (>= 10 recommended)
            and check its finite differences too; ``None`` skips that, as does a
            trajectory without a source.
        tolerance : float
            Relative slack for round-off.

        Returns
        -------
        VerificationReport
        """
        if not isinstance(limits, Limits):
            raise TypeError(f"limits must be a Limits, got {type(limits).__name__}")
        key = (limits, oversample, float(tolerance))
        known = self._reports.get(key)
        if known is None:
            known = self._reports[key] = self._verify(limits, oversample, tolerance)
        return known

    def _verify(
        self, limits: Limits, oversample: int | None, tolerance: float
    ) -> VerificationReport:
        checks: list[LimitCheck] = []
        quantities = [q for q in QUANTITIES if limits.limit(q) is not None]
        analytic = {
            "angular_velocity": self._omega,
            "angular_acceleration": self._alpha,
            "angular_jerk": self._jerk,
        }
        t0 = float(self._t[0])
        for qn in quantities:
            peak, at = -1.0, 0
            values = analytic[qn]
            for lo in range(0, len(values), _FD_CHUNK):  # block by block, like the rest
                mag = limits.magnitude(values[lo:lo + _FD_CHUNK])
                i = int(np.argmax(mag))
                if float(mag[i]) > peak:
                    peak, at = float(mag[i]), lo + i
            checks.append(self._peak_check(limits, qn, "analytic", peak, float(at), self._rate))
        measured_jerk = 0.0
        n = len(self)
        if n >= 2:
            peaks = self._fd.get((limits.per_axis, 0))
            if peaks is None:
                peaks = _fd_peaks(lambda idx: self._q[idx], n, self._rate, self._closed, limits)
                self._fd[(limits.per_axis, 0)] = peaks
            for qn in quantities:
                if peaks[qn][0] >= 0.0:
                    checks.append(self._peak_check(limits, qn, "finite_difference", *peaks[qn],
                                                   self._rate))
            measured_jerk = max(0.0, peaks["angular_jerk"][0])
        if oversample is not None and self._source is not None and n >= 2:
            if isinstance(oversample, (bool, np.bool_)) or not isinstance(
                oversample, numbers.Integral
            ):
                raise TypeError(f"oversample must be an int or None, got {oversample!r}")
            if oversample < 1:
                raise ValueError(f"oversample must be >= 1, got {oversample}")
            fine = self._rate * int(oversample)
            n_fine = n * oversample if self._closed else (n - 1) * oversample + 1
            source = self._source

            def resampled(idx: NDArray[np.intp]) -> FloatArray:
                return source.orientations(t0 + idx / fine)

            # resampled block by block: memory does not grow with the length
            # only the limited quantities (the control-rate pass above measures all three)
            wanted = tuple(quantities)
            key = (limits.per_axis, int(oversample), wanted)
            peaks = self._fd.get(key)
            if peaks is None:
                peaks = _fd_peaks(resampled, n_fine, fine, self._closed, limits, wanted)
                self._fd[key] = peaks
            for qn in quantities:
                if peaks[qn][0] >= 0.0:
                    checks.append(self._peak_check(limits, qn, "oversampled", *peaks[qn], fine))
        return VerificationReport(limits, tuple(checks), measured_jerk, float(tolerance))

    def _peak_check(self, limits: Limits, quantity: Quantity, method: Method, peak: float,
                    offset: float, rate: float) -> LimitCheck:
        lim = limits.limit(quantity)
        assert lim is not None
        time = float(self._t[0]) + offset / rate
        index = math.floor((time - float(self._t[0])) * self._rate + 1e-9)
        index = min(max(index, 0), len(self) - 1)
        return LimitCheck(quantity, method, lim, peak, peak / lim, time, index, rate)

    # -------------------------------------------------------------------- stopping
    def stop_from(self, index: int, limits: Limits, *, margin: float | None = None) -> Trajectory:
        """Decelerate along the path to rest from the state at sample ``index``.

        Samples ``[0, index)`` of this trajectory followed by the result form one
        continuous stream that ends at rest (zero angular velocity). The result's
        first sample is the state at ``index`` (its time ``t[index]``, or the
        continued time for a loop index ``>= len(self)``); a closed loop is
        followed across its seam as needed.

        Parameters
        ----------
        index : int
            Sample to start braking at (``0 <= index``; ``< len(self)`` for an open
            trajectory).
        limits : Limits
            Limits to brake within (usually the ones the loop was timed with).
        margin : float, optional
            Safety margin; defaults to the timing's.

        Raises
        ------
        ValueError
            Index out of range (also beyond :data:`MAX_STOP_TIME` seconds into a loop's
            stream), or a trajectory without a Timing (e.g. read from a file).
        LimitError
            When no stop within the limits is found.
        """
        if not isinstance(limits, Limits):
            raise TypeError(f"limits must be a Limits, got {type(limits).__name__}")
        if isinstance(index, (bool, np.bool_)) or not isinstance(index, numbers.Integral):
            raise TypeError(f"index must be an int, got {index!r}")
        m = len(self)
        index = int(index)
        if index < 0 or (not self._closed and index >= m):
            hi = "any index >= 0" if self._closed else f"0 <= index < {m}"
            raise ValueError(f"index {index} is out of range ({hi})")
        limits.require_bounded("a stop on the path")
        if index > MAX_STOP_TIME * self._rate:
            seconds = f"{index / self._rate:.3g}" if index < 10**300 else "about infinity"
            raise ValueError(
                f"index {shown(index)} is {seconds} s into the stream, more than the "
                f"{MAX_STOP_TIME:g} s (about 3 years) a stop can be timed from: give the index "
                f"of the sample in the stream being played (loop k, sample i: k * {m} + i)")
        if self._timing is None:
            raise ValueError(
                "stop_from needs a trajectory sampled from a Timing (this one has none, e.g. it "
                "was read from a file)"
            )
        return self._timing.stop_from(self, index, limits, margin=margin)
