"""Vectorised evaluation of the checks a :class:`~trajgen.sim.monitor.LimitMonitor` queued.

A monitor built with ``batch=N`` queues its ``check_*`` calls and evaluates them here, many
ticks at once, instead of one call at a time: the same checks of the same values, with the same
IEEE operations in the same order (so the same floats: ``math.atan2`` per tick where numpy's
``arctan2`` can differ in the last bit), the same peaks (the first of equal maxima) and the
same violations in the same order. :func:`evaluate` returns None for a queue it cannot take
vectorised (a missing vector, a value that is not a finite float, a zero quaternion, a
non-finite difference): the monitor then replays the queue call by call, which raises or
records exactly what the calls would have.

Pure functions on arrays; no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from trajgen.sim.monitor_records import Peak, Violation

__all__ = ["Batch", "CommandState", "Outcome", "evaluate"]

FloatArray = npt.NDArray[np.float64]

#: queued entries: ("c", t, q, w, a, h, index, where) for check_command, ("j", label, t, q,
#: qd, qdd, index, where) for check_joints, ("x", label, t, rates, accelerations, index,
#: where) for check_axes, ("v", t, quantity, axis, value, limit, unit, index, where) for
#: check_value; `where` is the stream location (index, time) or None
Entry = tuple[Any, ...]


@dataclass
class CommandState:
    """The previous command's finite-difference state (``None``: not set)."""

    q: list[float] | None
    w: list[float] | None
    a: list[float] | None
    carried_a: list[float] | None


@dataclass(frozen=True)
class Batch:
    """What the checks compare against (the monitor's settings)."""

    v_max: float | None
    a_max: float | None
    j_max: float | None
    per_axis: bool
    tol: float
    fd_tol: float
    joint_names: tuple[str, ...]
    qd_max: list[float] | None
    qdd_max: list[float] | None
    axis_names: tuple[str, ...]
    axis_v_max: list[float] | None
    axis_a_max: list[float] | None
    labels: dict[str, tuple[str, str]]


@dataclass
class Outcome:
    """Peak candidates ``quantity -> (ratio, seq, Peak)`` and violations sorted as found."""

    state: CommandState
    peaks: dict[str, tuple[float, int, Peak]]
    violations: list[Violation]


_WORLD = ("x", "y", "z")


class _Collect:
    def __init__(self) -> None:
        self.peaks: dict[str, tuple[float, int, Peak]] = {}
        self.found: list[tuple[int, int, int, Violation]] = []

    def peak(self, quantity: str, ratio: float, seq: int, make: Any) -> None:
        old = self.peaks.get(quantity)
        if old is None or ratio > old[0] or (ratio == old[0] and seq < old[1]):
            self.peaks[quantity] = (ratio, seq, make())


# The per-call forms (LimitMonitor's); the vectorised ones below repeat their operations.


def as_floats(values: npt.ArrayLike, n: int, name: str, what: str) -> list[float]:
    """``values`` as ``n`` finite Python floats (a new list; cheap for a float64 row or a list
    of floats), else ValueError."""
    out: list[float]
    if (isinstance(values, np.ndarray) and type(values) is np.ndarray
            and values.shape == (n,) and values.dtype == np.float64):
        out = values.tolist()
    elif isinstance(values, list) and len(values) == n:
        try:
            out = list(map(float, values))
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be {what}, got {values!r}") from None
    else:
        arr = np.asarray(values, dtype=float)
        if arr.shape != (n,):
            raise ValueError(f"{name} must be {what}, got shape {arr.shape}")
        out = arr.tolist()
    if not all(map(math.isfinite, out)):
        raise ValueError(f"{name} must be {what}, got a non-finite value")
    return out


def unit_quaternion(values: npt.ArrayLike, name: str) -> list[float]:
    x, y, z, w = as_floats(values, 4, name, "4 finite values (x, y, z, w)")
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if norm == 0.0:
        raise ValueError(f"{name} must not be zero")
    return [x / norm, y / norm, z / norm, w / norm]


def vector3(values: npt.ArrayLike | None, name: str) -> list[float] | None:
    if values is None:
        return None
    return as_floats(values, 3, name, "3 finite values")


def rotvec_between(q: list[float], p: list[float]) -> list[float]:
    """Rotation vector (rad) of ``q p^-1`` (short arc), plain floats."""
    x1, y1, z1, w1 = q
    x2, y2, z2, w2 = -p[0], -p[1], -p[2], p[3]
    x = w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2
    y = w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2
    z = w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2
    w = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
    if w < 0.0:
        x, y, z, w = -x, -y, -z, -w
    n = math.sqrt(x * x + y * y + z * z)
    if n == 0.0:
        return [0.0, 0.0, 0.0]
    f = 2.0 * math.atan2(n, w) / n
    return [x * f, y * f, z * f]


def _rows(values: list[Any], n: int) -> FloatArray | None:
    """Stacked float64 rows of `n` finite values each, or None (replay the queue)."""
    try:
        arr = np.array(values, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    if arr.shape != (len(values), n) or not np.isfinite(arr).all():
        return None
    return arr


def _chain(first: list[float], rows: FloatArray) -> FloatArray:
    """``rows`` shifted down by one, `first` on top (the previous row of each)."""
    return np.concatenate([np.asarray(first, dtype=np.float64)[None, :], rows[:-1]])


#: the queued calls of a batch and where their time, index and stream location are
Meta = tuple[list[tuple[int, Entry]], int, int, int]


def _tool(out: _Collect, cfg: Batch, sub: int, quantity: str, vec: FloatArray, limit: float,
          unit: str, tol: float, meta: Meta) -> bool:
    """One tool quantity over the batch (``LimitMonitor._tool_check`` per row)."""
    rows, t_at, index_at, where_at = meta
    if cfg.per_axis:
        values = np.abs(vec)
        top = values.max(axis=1)
        comp = values.argmax(axis=1)
    else:
        x, y, z = vec[:, 0], vec[:, 1], vec[:, 2]
        top = np.sqrt(x * x + y * y + z * z)
        comp = np.zeros(len(top), dtype=np.int64)
        values = top[:, None]
    ratio = top / limit
    if not np.isfinite(ratio).all():
        return False
    k = int(ratio.argmax())
    names = _WORLD if cfg.per_axis else ("norm",)
    out.peak(quantity, float(ratio[k]), rows[k][0], lambda: Peak(
        float(ratio[k]), rows[k][1][t_at], names[int(comp[k])], float(top[k]), limit, unit))
    bound = limit * (1.0 + tol)
    for r in np.flatnonzero(top > bound).tolist():
        seq, e = rows[r]
        for c, v in enumerate(values[r].tolist()):
            if v > bound:
                out.found.append((seq, sub, c, Violation(
                    e[t_at], quantity, names[c], v, limit, unit, e[index_at], *_at(e[where_at]))))
    return True


def _listed(out: _Collect, sub: int, quantity: str, names: Sequence[str], vals: FloatArray,
            limits: list[float], unit: str, tol: float, meta: Meta) -> bool:
    """One per-name quantity over the batch (``LimitMonitor._check_list`` per row)."""
    rows, t_at, index_at, where_at = meta
    mags = np.abs(vals)
    lims = np.asarray(limits, dtype=np.float64)
    ratios = mags / lims
    if not np.isfinite(ratios).all():
        return False
    top = ratios.max(axis=1)
    comp = ratios.argmax(axis=1)
    k = int(top.argmax())
    i = int(comp[k])
    out.peak(quantity, float(top[k]), rows[k][0], lambda: Peak(
        float(top[k]), rows[k][1][t_at], names[i], float(mags[k, i]), limits[i], unit))
    for r in np.flatnonzero(top > 1.0 + tol - 1e-12).tolist():
        seq, e = rows[r]
        for c, (v, lim) in enumerate(zip(mags[r].tolist(), limits, strict=True)):
            if v > lim * (1.0 + tol):
                out.found.append((seq, sub, c, Violation(
                    e[t_at], quantity, names[c], v, lim, unit, e[index_at], *_at(e[where_at]))))
    return True


def _at(where: tuple[int, float] | None) -> tuple[int | None, float | None]:
    return (None, None) if where is None else where


def _commands(out: _Collect, cfg: Batch, state: CommandState, rows: list[tuple[int, Entry]]
              ) -> CommandState | None:
    """The queued check_command calls (``LimitMonitor.check_command`` per row)."""
    if state.q is None or state.w is None or state.a is None or state.carried_a is None:
        return None
    q = _rows([e[2] for _, e in rows], 4)
    if q is None or any(e[3] is None or e[4] is None for _, e in rows):
        return None
    w = _rows([e[3] for _, e in rows], 3)
    a = _rows([e[4] for _, e in rows], 3)
    if w is None or a is None:
        return None
    x, y, z, s = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    norm = np.sqrt(x * x + y * y + z * z + s * s)
    if not (norm > 0.0).all():
        return None
    unit = q / norm[:, None]
    prev = _chain(state.q, unit)
    x1, y1, z1, w1 = unit[:, 0], unit[:, 1], unit[:, 2], unit[:, 3]
    x2, y2, z2, w2 = -prev[:, 0], -prev[:, 1], -prev[:, 2], prev[:, 3]
    rx = w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2
    ry = w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2
    rz = w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2
    rw = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
    flip = rw < 0.0
    rx, ry, rz, rw = (np.where(flip, -v, v) for v in (rx, ry, rz, rw))
    n = np.sqrt(rx * rx + ry * ry + rz * rz)
    atan2 = math.atan2
    angle = np.array([atan2(a_, b_) for a_, b_ in zip(n.tolist(), rw.tolist(), strict=True)])
    zero = n == 0.0
    f = 2.0 * angle / np.where(zero, 1.0, n)
    rv = np.stack([np.where(zero, 0.0, rx * f), np.where(zero, 0.0, ry * f),
                   np.where(zero, 0.0, rz * f)], axis=1)
    h = np.array([e[5] for _, e in rows], dtype=np.float64)[:, None]
    w_fd = rv / h
    a_fd = (w_fd - _chain(state.w, w_fd)) / h
    j_fd = (a_fd - _chain(state.a, a_fd)) / h
    j_carried = (a - _chain(state.carried_a, a)) / h
    meta: Meta = (rows, 1, 6, 7)
    v_max, a_max, j_max = cfg.v_max, cfg.a_max, cfg.j_max
    if v_max is not None and a_max is not None:
        strict, loose = cfg.tol, cfg.fd_tol
        checks: list[tuple[str, FloatArray, float, str, float]] = [
            ("tool angular velocity", w, v_max, "rad/s", strict),
            ("tool angular acceleration", a, a_max, "rad/s^2", strict)]
        if j_max is not None:
            checks.append(("tool angular jerk", j_carried, j_max, "rad/s^3", loose))
        checks += [("tool angular velocity (finite difference)", w_fd, v_max, "rad/s", strict),
                   ("tool angular acceleration (finite difference)", a_fd, a_max, "rad/s^2",
                    loose)]
        if j_max is not None:
            checks.append(("tool angular jerk (finite difference)", j_fd, j_max, "rad/s^3",
                           loose))
        for sub, (quantity, vec, limit, unit_, tol) in enumerate(checks):
            if not _tool(out, cfg, sub, quantity, vec, limit, unit_, tol, meta):
                return None
    if not (np.isfinite(w_fd).all() and np.isfinite(a_fd).all() and np.isfinite(j_fd).all()):
        return None
    return CommandState(unit[-1].tolist(), w_fd[-1].tolist(), a_fd[-1].tolist(),
                        a[-1].tolist())


def _joints(out: _Collect, cfg: Batch, label: str, rows: list[tuple[int, Entry]]) -> bool:
    """The queued check_joints calls of one label (``LimitMonitor.check_joints`` per row)."""
    n = len(cfg.joint_names)
    if any(e[3] is None or e[4] is None or e[5] is None for _, e in rows):
        return False
    q, qd, qdd = (_rows([e[k] for _, e in rows], n) for k in (3, 4, 5))
    if q is None or qd is None or qdd is None:
        return False
    quantities = cfg.labels[label]
    meta: Meta = (rows, 2, 6, 7)
    if cfg.qd_max is not None and not _listed(out, 0, quantities[0], cfg.joint_names, qd,
                                              cfg.qd_max, "rad/s", cfg.tol, meta):
        return False
    return cfg.qdd_max is None or _listed(out, 1, quantities[1], cfg.joint_names, qdd,
                                          cfg.qdd_max, "rad/s^2", cfg.tol, meta)


def _axes(out: _Collect, cfg: Batch, label: str, rows: list[tuple[int, Entry]]) -> bool:
    """The queued check_axes calls of one label (``LimitMonitor.check_axes`` per row)."""
    rates = _rows([e[3] for _, e in rows], 2)
    if rates is None:
        return False
    quantities = cfg.labels["axes " + label]
    meta: Meta = (rows, 2, 5, 6)
    if cfg.axis_v_max is not None and not _listed(out, 0, quantities[0], cfg.axis_names,
                                                  rates, cfg.axis_v_max, "rad/s", cfg.tol, meta):
        return False
    with_acc = [e[4] is not None for _, e in rows]
    if not any(with_acc):
        return True
    if not all(with_acc):
        return False
    acc = _rows([e[4] for _, e in rows], 2)
    if acc is None:
        return False
    return cfg.axis_a_max is None or _listed(out, 1, quantities[1], cfg.axis_names, acc,
                                             cfg.axis_a_max, "rad/s^2", cfg.tol, meta)


def evaluate(queue: dict[tuple[str, str], list[tuple[int, Entry]]], cfg: Batch,
             state: CommandState) -> Outcome | None:
    """Evaluate the queued calls vectorised: `queue` holds them by kind (``"c"``, ``"j"``,
    ``"x"``, ``"v"``) and label, each with its number in the order of the calls. None: replay
    them call by call instead."""
    out = _Collect()
    new_state = state
    commands = queue.get(("c", ""))
    if commands:
        found = _commands(out, cfg, state, commands)
        if found is None:
            return None
        new_state = found
    for (kind, label), rows in queue.items():
        if kind == "j":
            ok = _joints(out, cfg, label, rows)
        elif kind == "x":
            ok = _axes(out, cfg, label, rows)
        else:
            continue
        if not ok:
            return None
    for seq, (_, t, quantity, axis, value, limit, unit, index, where) in queue.get(("v", ""), []):
        v = abs(value)
        ratio = v / limit
        out.peak(quantity, ratio, seq, lambda t=t, axis=axis, v=v, limit=limit, unit=unit,
                 ratio=ratio: Peak(ratio, t, axis, v, limit, unit))
        if ratio > 1.0 + cfg.tol - 1e-12 and v > limit * (1.0 + cfg.tol):
            out.found.append((seq, 0, 0, Violation(t, quantity, axis, v, limit, unit, index,
                                                   *_at(where))))
    out.found.sort(key=lambda item: item[:3])
    return Outcome(new_state, out.peaks, [item[3] for item in out.found])
