"""Servo-following model of a UR e-Series arm streaming ``servoL`` targets.

Pure simulation: no I/O, no clock (virtual time advances only when the model is stepped), no
global mutable state.

The model
---------
One call of :meth:`SimArm.servo_l` (target pose, ``dt``) does what a UR controller does with
one ``servoL`` command, as far as the motion is concerned:

1. **Inverse kinematics.**  The target flange pose ``[x, y, z, rx, ry, rz]`` is solved with
   :func:`~trajgen.drivers.ur.kinematics.solve_nearest` on the branch nearest the *current* joints,
   giving a
   joint target ``q*``.  :class:`~trajgen.drivers.errors.Unreachable` and
   :class:`~trajgen.drivers.errors.Singularity`
   propagate unchanged (the arm does not move); the singularity tolerance is
   ``singularity_tolerance`` (default ``1e-3``: ``|sin q5|``, ``|sin q3|`` below 0.001, or the
   wrist centre within 1 mm of the shoulder singularity).
2. **Lookahead smoothing.**  A reference ``r`` follows ``q*`` as a first-order low-pass filter
   with time constant ``lookahead_time`` (exactly discretised:
   ``r += (q* - r) (1 - exp(-h / lookahead_time))`` per controller tick ``h``).  UR documents
   ``lookahead_time`` as the time that "smoothens the trajectory"; the consequence modelled here
   is the lag a servo stream shows: a target moving at constant joint speed ``v`` is followed
   about ``v * lookahead_time`` behind once the transient has died out (``v (T - 3h/2)`` to
   first order in ``h``), so the tracking error of a stream is about its speed times the
   lookahead time.  This is a model of the behaviour, not UR's (unpublished) controller.
3. **Proportional position loop with gain.**  The joints are driven towards ``r`` with the
   reference's own velocity as feed-forward plus the proportional correction
   ``gain * (r - q)`` (exactly discretised, ``(1 - exp(-gain h)) / h``), the correction limited
   to the braking speed ``sqrt(2 a_max |r - q|)`` so that an acceleration-limited joint does
   not overshoot a large step; the commanded speed is further limited to
   ``sqrt(2 a_max |q* - q|)``, the speed from which the joint can still stop at the target
   (this adds lag only above ``2 a_max lookahead_time``, 2.8 rad/s with the defaults).
4. **Joint limits.**  The commanded joint velocity is capped so the change per tick is at most
   ``a_max h`` and the speed at most the model's ``joint_velocity_limits`` (both hard caps:
   the simulated joints *never* exceed them; a plan that asks for more falls behind instead,
   which the demanded joint velocity of :attr:`SimArm.demanded_joint_velocities` and the
   tracking error make visible).  Positions integrate the new velocity (semi-implicit Euler).

``servo_l`` with ``dt`` longer than one controller period ``1 / rate`` runs
``round(dt * rate)`` equal internal ticks (the controller interpolates at its own rate).
The model knows nothing of dynamics, payload, protective stops or the ``[-2 pi, 2 pi]`` joint
range beyond what :func:`~trajgen.drivers.ur.kinematics.solve_nearest` enforces; the flange is the
tool
centre point (zero TCP offset).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation
from trajgen.drivers.ur.kinematics import (
    HOME_JOINTS,
    JOINT_NAMES,
    UR5E,
    URModel,
    forward,
    get_model,
    matrix_to_pose,
    pose_to_matrix,
    singularity_measures,
    solve_nearest,
)
from trajgen.drivers.validate import positive

__all__ = ["HOME_JOINTS", "JOINT_NAMES", "ArmHistory", "SimArm"]

FloatArray = npt.NDArray[np.float64]

@dataclass(frozen=True)
class ArmHistory:
    """Recorded state of a :class:`SimArm`, one row per controller tick (after the tick).

    Attributes
    ----------
    t : ndarray, shape (N,)
        Virtual time (s) since the model was created or reset.
    joints : ndarray, shape (N, 6)
        Joint angles (rad).
    joint_velocities : ndarray, shape (N, 6)
        Joint speeds (rad/s).
    joint_accelerations : ndarray, shape (N, 6)
        Joint accelerations over the tick (rad/s^2).
    target_joints : ndarray, shape (N, 6)
        The inverse-kinematics joint target ``q*`` being followed (rad).
    """

    t: FloatArray
    joints: FloatArray
    joint_velocities: FloatArray
    joint_accelerations: FloatArray
    target_joints: FloatArray

    def __len__(self) -> int:
        return int(self.t.shape[0])


#: Ticks of history kept as rows before they are stacked into arrays.
_BLOCK = 256


def _stacked(rows: list[tuple[float, list[float], list[float], list[float], list[float]]]
             ) -> tuple[FloatArray, ...]:
    """History rows as arrays: t (N,), joints, speeds, accelerations, targets (N, 6)."""
    if not rows:
        empty = np.zeros((0, 6))
        return np.zeros(0), empty, empty.copy(), empty.copy(), empty.copy()
    return tuple(np.array(column, dtype=float) for column in zip(*rows, strict=True))


def _joint_vector(q: npt.ArrayLike, name: str) -> FloatArray:
    arr = np.array(q, dtype=float)
    if arr.shape != (6,):
        raise ValueError(f"{name} must have shape (6,), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def _joint_list(q: npt.ArrayLike | list[float], name: str) -> list[float]:
    """``q`` as 6 finite Python floats (a new list); cheap for a list or a float64 row."""
    out: list[float]
    if type(q) is list and len(q) == 6:
        out = [float(v) for v in q]
    elif type(q) is np.ndarray and q.shape == (6,) and q.dtype == np.float64:
        out = q.tolist()
    else:
        out = _joint_vector(q, name).tolist()
        return out
    if not all(map(math.isfinite, out)):
        raise ValueError(f"{name} must be finite")
    return out


class SimArm:
    """A simulated UR e-Series arm that follows streamed ``servoL`` / ``servoJ`` targets.

    See the module docstring for the model.  All state is in virtual time: nothing happens
    between calls.

    Parameters
    ----------
    model : URModel or str, optional
        Kinematics and limits (:data:`~trajgen.drivers.ur.kinematics.UR5E` by default, or a name
        such as
        ``"ur10e"``).
    home_joints : array_like, shape (6,), optional
        Initial joint angles (rad); :data:`HOME_JOINTS` by default.  Must not be singular.
    lookahead_time : float, optional
        Smoothing time constant (s); UR accepts ``[0.03, 0.2]``, default 0.1.
    gain : float, optional
        Proportional gain of the position loop (1/s); UR accepts ``[100, 2000]``, default 300.
    rate : float, optional
        Controller rate (Hz), 500 for the e-Series (125 for a CB3).
    singularity_tolerance : float, optional
        Passed to :func:`~trajgen.drivers.ur.kinematics.solve_nearest`.
    history_length : int or None, optional
        Keep at most this many ticks of :attr:`history` (``None``: all).

    Raises
    ------
    ValueError
        For invalid parameters or a singular home posture.
    """

    def __init__(
        self,
        model: URModel | str = UR5E,
        *,
        home_joints: npt.ArrayLike = HOME_JOINTS,
        lookahead_time: float = 0.1,
        gain: float = 300.0,
        rate: float = 500.0,
        singularity_tolerance: float = 1e-3,
        history_length: int | None = None,
    ) -> None:
        if isinstance(model, str):
            model = get_model(model)
        if not isinstance(model, URModel):
            raise TypeError(f"model must be a URModel or a model name, got {type(model).__name__}")
        self._model = model
        self._lookahead = positive(lookahead_time, "lookahead_time")
        self._gain = positive(gain, "gain")
        self._rate = positive(rate, "rate")
        tol = float(singularity_tolerance)
        if not math.isfinite(tol) or tol < 0.0:
            raise ValueError(f"singularity_tolerance must be >= 0, got {singularity_tolerance!r}")
        self._sing_tol = tol
        if history_length is not None and (
            isinstance(history_length, bool) or int(history_length) < 1
        ):
            raise ValueError(f"history_length must be a positive int or None, got {history_length}")
        self._history_length = None if history_length is None else int(history_length)
        self._vmax: list[float] = np.broadcast_to(
            np.asarray(model.joint_velocity_limits, dtype=float), (6,)).tolist()
        self._amax = float(model.joint_acceleration_limit)
        self._consts = (math.nan, 0.0, 0.0)  # (h, alpha, gain) of the last tick length
        self._home = _joint_vector(home_joints, "home_joints")
        self.reset(self._home)

    # ----------------------------------------------------------------- state

    def reset(self, joints: npt.ArrayLike | None = None) -> None:
        """Put the arm at rest at `joints` (default: the home joints), time 0, empty history.

        Raises
        ------
        ValueError
            If `joints` is not 6 finite values or is within the singularity tolerance.
        """
        q = self._home.copy() if joints is None else _joint_vector(joints, "joints")
        measures = singularity_measures(self._model, q)
        for kind in ("wrist", "elbow", "shoulder"):
            value = float(getattr(measures, kind))
            if value < self._sing_tol:
                raise ValueError(
                    f"joints {np.round(q, 6).tolist()} are at a {kind} singularity "
                    f"(measure {value:.3g} < {self._sing_tol:g})"
                )
        # The state is kept in Python floats (lists of 6): a tick does a few dozen scalar
        # operations, which numpy would make 10x slower through its per-call overhead.
        self._q: list[float] = q.tolist()
        self._qd: list[float] = [0.0] * 6
        self._qdd: list[float] = [0.0] * 6
        self._target: list[float] = q.tolist()
        self._reference: list[float] = q.tolist()
        self._demanded: list[float] = [0.0] * 6
        self._time = 0.0
        self._ticks = 0
        self._start_position = np.asarray(forward(self._model, q)[:3, 3], dtype=float)
        # the last ticks as rows of floats, and older ones stacked into blocks of arrays
        # (kept as rows they would be freed long after, cold: a long dry run slowed by 20%)
        self._history: list[tuple[float, list[float], list[float], list[float], list[float]]]
        self._history = []
        self._blocks: deque[tuple[FloatArray, ...]] = deque()
        self._block_rows = 0

    @property
    def model(self) -> URModel:
        """The arm's kinematics and limits."""
        return self._model

    @property
    def rate(self) -> float:
        """Controller rate (Hz)."""
        return self._rate

    @property
    def period(self) -> float:
        """Controller period ``1 / rate`` (s)."""
        return 1.0 / self._rate

    @property
    def lookahead_time(self) -> float:
        """Smoothing time constant (s)."""
        return self._lookahead

    @property
    def gain(self) -> float:
        """Proportional gain of the position loop (1/s)."""
        return self._gain

    @property
    def time(self) -> float:
        """Virtual time (s) since creation or :meth:`reset`."""
        return self._time

    @property
    def ticks(self) -> int:
        """Controller ticks simulated since creation or :meth:`reset`."""
        return self._ticks

    @property
    def joints(self) -> FloatArray:
        """Current joint angles (rad), shape (6,) (a copy)."""
        return np.array(self._q, dtype=float)

    def joint_list(self) -> list[float]:
        """Current joint angles (rad) as 6 Python floats (a copy; the per-tick accessor)."""
        return list(self._q)

    def state_lists(self) -> tuple[list[float], list[float], list[float]]:
        """Joints, joint speeds and accelerations now, as the arm's own lists of 6 floats
        (not copies: the arm never changes a list in place, each tick makes new ones)."""
        return self._q, self._qd, self._qdd

    def velocity_list(self) -> list[float]:
        """Current joint speeds (rad/s) as 6 Python floats (a copy)."""
        return list(self._qd)

    def acceleration_list(self) -> list[float]:
        """Joint accelerations over the last tick (rad/s^2) as 6 Python floats (a copy)."""
        return list(self._qdd)

    @property
    def joint_velocities(self) -> FloatArray:
        """Current joint speeds (rad/s), shape (6,) (a copy)."""
        return np.array(self._qd, dtype=float)

    @property
    def joint_accelerations(self) -> FloatArray:
        """Joint accelerations over the last tick (rad/s^2), shape (6,) (a copy)."""
        return np.array(self._qdd, dtype=float)

    @property
    def target_joints(self) -> FloatArray:
        """The joint target ``q*`` being followed (rad), shape (6,) (a copy)."""
        return np.array(self._target, dtype=float)

    @property
    def demanded_joint_velocities(self) -> FloatArray:
        """Joint speed the last command asked for (rad/s), shape (6,).

        ``(q*_new - q*_old) / dt`` of the last :meth:`servo_l` / :meth:`servo_j` call: what the
        stream demands of the joints, before any limit is applied (zero after :meth:`stop`).
        """
        return np.array(self._demanded, dtype=float)

    @property
    def start_position(self) -> FloatArray:
        """Flange position (m) at creation or the last :meth:`reset`, shape (3,)."""
        return np.array(self._start_position, dtype=float)

    @property
    def history(self) -> ArmHistory:
        """The recorded ticks as stacked arrays (see :class:`ArmHistory`)."""
        blocks = [*self._blocks, _stacked(self._history)]
        keep = self._history_length
        columns = [np.concatenate([b[c] for b in blocks]) for c in range(5)]
        if keep is not None:
            columns = [c[max(0, len(c) - keep):] for c in columns]
        return ArmHistory(*columns)

    def _recorded(self) -> None:
        """Stack the rows of the last ticks into a block; drop blocks older than the history."""
        block = _stacked(self._history)
        self._history = []
        self._blocks.append(block)
        self._block_rows += len(block[0])
        keep = self._history_length
        if keep is not None:
            while self._block_rows - len(self._blocks[0][0]) >= keep:
                self._block_rows -= len(self._blocks.popleft()[0])

    # ----------------------------------------------------------------- kinematics

    def tcp_matrix(self) -> FloatArray:
        """Flange transform base -> tool (forward kinematics of the current joints), (4, 4)."""
        return np.asarray(forward(self._model, np.array(self._q)), dtype=float)

    def tcp_pose(self) -> FloatArray:
        """Flange pose ``[x, y, z, rx, ry, rz]`` (m, rotation vector in rad), shape (6,)."""
        return np.asarray(matrix_to_pose(self.tcp_matrix()), dtype=float)

    def tool_rotation(self) -> Rotation:
        """Orientation of the tool (flange) frame in the base frame."""
        return Rotation.from_matrix(self.tcp_matrix()[:3, :3])

    def tool_position(self) -> FloatArray:
        """Position of the tool (flange) origin in the base frame (m), shape (3,)."""
        return np.asarray(self.tcp_matrix()[:3, 3], dtype=float)

    def solve(self, pose: npt.ArrayLike, reference: npt.ArrayLike | None = None) -> FloatArray:
        """Joint target for a flange pose, on the branch nearest `reference` (default: current).

        Does not change the state.

        Parameters
        ----------
        pose : array_like, shape (6,)
            ``[x, y, z, rx, ry, rz]`` in metres and radians.
        reference : array_like, shape (6,), optional
            Joints (rad) whose nearest branch is wanted.

        Returns
        -------
        ndarray, shape (6,)

        Raises
        ------
        Unreachable, Singularity
            From :func:`~trajgen.drivers.ur.kinematics.solve_nearest`.
        """
        ref = np.array(self._q) if reference is None else _joint_vector(reference, "reference")
        return solve_nearest(
            self._model, pose_to_matrix(pose), ref, singularity_tolerance=self._sing_tol
        )

    def pose_for(self, rotation: Rotation, position: npt.ArrayLike | None = None) -> FloatArray:
        """Flange pose with orientation `rotation` at `position` (default :attr:`start_position`).

        Returns
        -------
        ndarray, shape (6,)
            ``[x, y, z, rx, ry, rz]``.
        """
        if not isinstance(rotation, Rotation) or not rotation.single:
            raise TypeError("rotation must be a single scipy Rotation")
        p = self._start_position if position is None else np.asarray(position, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"position must be 3 finite values (m), got {position!r}")
        return np.concatenate([p, rotation.as_rotvec()])

    # ----------------------------------------------------------------- commands

    def servo_l(self, target_pose: npt.ArrayLike, dt: float | None = None) -> FloatArray:
        """Follow a flange pose target for `dt` seconds (one ``servoL`` command).

        Parameters
        ----------
        target_pose : array_like, shape (6,)
            ``[x, y, z, rx, ry, rz]`` (m, rad) in the base frame.
        dt : float, optional
            Duration of the command (s); default one controller period.

        Returns
        -------
        ndarray, shape (6,)
            The joint target ``q*`` (rad).

        Raises
        ------
        Unreachable, Singularity
            The pose cannot be solved; the arm keeps its state (it does not move).
        """
        q_target = self.solve(target_pose)
        self.servo_j(q_target, dt)
        return q_target

    def servo_orientation(
        self,
        rotation: Rotation,
        dt: float | None = None,
        *,
        position: npt.ArrayLike | None = None,
    ) -> FloatArray:
        """:meth:`servo_l` to a tool orientation at a fixed position.

        The position defaults to :attr:`start_position` (the flange position at the start).

        Returns
        -------
        ndarray, shape (6,)
            The joint target (rad).
        """
        return self.servo_l(self.pose_for(rotation, position), dt)

    def servo_j(self, q_target: npt.ArrayLike | list[float], dt: float | None = None) -> None:
        """Follow a joint target for `dt` seconds (one ``servoJ`` command).

        Parameters
        ----------
        q_target : array_like, shape (6,)
            Joint target (rad).
        dt : float, optional
            Duration of the command (s); default one controller period.
        """
        target = _joint_list(q_target, "q_target")
        self.servo_joints(target, self.period if dt is None else positive(dt, "dt"))

    def servo_joints(self, target: list[float], duration: float) -> None:
        """:meth:`servo_j` for a joint target the caller has checked: 6 finite Python floats
        in a list that nobody changes afterwards (the arm keeps it), `duration` > 0 s (the
        per-tick path of the simulated driver, which reuses the pre-flight's solutions)."""
        self._demanded = [(v - p) / duration for v, p in zip(target, self._target, strict=True)]
        self._target = target
        n = max(1, round(duration * self._rate))
        h = duration / n
        for _ in range(n):
            self._tick(h)

    def step(self, dt: float | None = None) -> None:
        """Advance `dt` seconds (default one period) following the current target."""
        duration = self.period if dt is None else positive(dt, "dt")
        self._demanded = [0.0] * 6
        n = max(1, round(duration * self._rate))
        for _ in range(n):
            self._tick(duration / n)

    def stop(self, max_time: float = 10.0) -> float:
        """Decelerate every joint at the acceleration limit to rest and hold there.

        Runs the controller ticks needed (virtual time advances); afterwards the target is the
        rest position and the velocities are exactly zero.

        Parameters
        ----------
        max_time : float, optional
            Safety bound on the simulated stopping time (s).

        Returns
        -------
        float
            The stopping time (s).
        """
        h = self.period
        elapsed = 0.0
        limit = positive(max_time, "max_time")
        step = self._amax * h
        while any(v != 0.0 for v in self._qd) and elapsed < limit:
            qd_new = [0.0 if abs(v) <= step else v - math.copysign(step, v) for v in self._qd]
            self._advance(qd_new, h)
            elapsed += h
        self._target = list(self._q)
        self._reference = list(self._q)
        self._demanded = [0.0] * 6
        return elapsed

    def drive(self, qd: npt.ArrayLike, h: float) -> None:
        """Move every joint at `qd` for one tick of `h` seconds: a motion the controller plans
        itself (moveJ / moveL profiles, speedJ / speedL, stopJ / stopL).

        The servo filter is bypassed and re-seeded at the new position, so that a servo stream
        started afterwards begins from rest there.

        Parameters
        ----------
        qd : array_like, shape (6,)
            Joint velocities (rad/s) over the tick.
        h : float
            Tick length (s).
        """
        velocity = _joint_list(qd, "qd")
        self._advance(velocity, positive(h, "h"))
        self._target = list(self._q)
        self._reference = list(self._q)
        self._demanded = list(velocity)

    # ----------------------------------------------------------------- internals

    def _tick(self, h: float) -> None:
        # Joint by joint in Python floats (the same IEEE operations as the vector form
        # ``clip(ff + sign(e) min(|e| (1 - exp(-g h)) / h, sqrt(2 a |e|)), ...)``, without
        # numpy's per-call overhead on 6-vectors).
        consts = self._consts
        if consts[0] != h:  # the same tick length as last time, nearly always
            alpha = 1.0 - math.exp(-h / self._lookahead)
            consts = self._consts = (h, alpha, (1.0 - math.exp(-self._gain * h)) / h)
        _, alpha, gain = consts
        amax = self._amax
        step = amax * h
        ref_old = self._reference
        target = self._target
        q = self._q
        qd = self._qd
        vmax = self._vmax
        two_amax = 2.0 * amax
        sqrt = math.sqrt
        ref_new = []
        qd_new = []
        qdd_new = []
        q_new = []
        # min / max written as comparisons (the same choices as min(max(...)), cheaper)
        for r0, goal, x, v0, v_max in zip(ref_old, target, q, qd, vmax, strict=True):
            r = r0 + (goal - r0) * alpha
            error = r - x
            size = abs(error)
            correction = size * gain
            brake = sqrt(two_amax * size)
            if brake < correction:
                correction = brake
            desired = (r - r0) / h
            if error > 0.0:
                desired += correction
            elif error < 0.0:
                desired -= correction
            # Never faster than the speed from which the joint can still stop at the target.
            v_stop = sqrt(two_amax * abs(goal - x))
            if desired < -v_stop:
                desired = -v_stop
            if desired > v_stop:
                desired = v_stop
            v = desired
            if v < v0 - step:
                v = v0 - step
            if v > v0 + step:
                v = v0 + step
            if v < -v_max:
                v = -v_max
            if v > v_max:
                v = v_max
            qd_new.append(v)
            ref_new.append(r)
            qdd_new.append((v - v0) / h)  # what _advance does, in the same loop
            q_new.append(x + v * h)
        self._reference = ref_new
        self._qdd = qdd_new
        self._qd = qd_new
        self._q = q_new
        self._time += h
        self._ticks += 1
        history = self._history
        history.append((self._time, q_new, qd_new, qdd_new, target))
        if len(history) >= _BLOCK:
            self._recorded()

    def _advance(self, qd_new: list[float], h: float) -> None:
        """Take ``qd_new`` (a list this object owns from now on) for one tick of ``h``."""
        self._qdd = [(v - p) / h for v, p in zip(qd_new, self._qd, strict=True)]
        self._qd = qd_new
        self._q = [x + v * h for x, v in zip(self._q, qd_new, strict=True)]
        self._time += h
        self._ticks += 1
        # the lists are never mutated in place (each tick makes new ones), so they are shared
        self._history.append((self._time, self._q, qd_new, self._qdd, self._target))
        if len(self._history) >= _BLOCK:
            self._recorded()
