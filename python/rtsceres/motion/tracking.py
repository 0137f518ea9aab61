"""Lock-on tracking of a moving prism: the servo loop, the lock state and the measured stream.

A locked instrument (ATR lock) measures, in every servo tick, the offset e of the prism from its
line of sight in its ATR camera, and commands the axis speeds from it. Per axis, in control
space (Hz, V; rad), with the tick h = 1 / servo_rate, the latency L = m h + f (0 <= f < h) from
an ATR exposure to its command, the gain K (1/s) and the feed-forward c of the target's rate
estimated from the last two ATR fixes (y_k = axis + offset, the target's controls):

    u_k = clamp(K e_k + c (y_k - y_{k-1}) / h)      speed limit, and |u_k - u_{k-1}| <= a h
    axis_{k+1} = axis_k + f u_{k-m-1} + (h - f) u_{k-m}     (u_k acts from t_k + L on)

Steady-state lag at a constant target rate w (the target's controls y = y0 + w t): with e
constant, every u is the same and the axis moves by h u per tick, so u = w, and u = K e + c w
gives e = (1 - c) w / K, whatever the latency. The default c = 1 (a predicting instrument)
tracks a constant rate without lag; c = 0 is a plain proportional loop with lag w / K.
Stability: without speed or acceleration limits the error obeys
e_{k+1} = e_k - K h e_{k-m} (f = 0) plus the constant rate term, with the characteristic
polynomial z^(m+1) - z^m + K h; the defaults (K = 5/s, h = 0.05 s, L = h: m = 1) give
z^2 - z + 1/4, a double root at 1/2: critically damped, the error halves every tick.

Lock state (the codes of GeoCOM's MOT_ReadLockStatus): LOCKED (1) while the prism is inside the
ATR field of view (the offset angle sqrt((e_Hz sin V)^2 + e_V^2) <= field_of_view / 2);
PREDICTING (2) when it leaves it: the axes go on at the last command for up to
``prediction_time`` seconds, and the lock returns if the prism comes back into view; then LOST
(0): the axes brake to rest, and the instrument stays lost (a new lock-in is needed). A target
faster than the axes' speed limit outruns them: the offset grows at (w - limit), leaves the field
of view, and the lock is lost.

Defaults (`LockOn`): a field of view of 1.5 deg and a lock-mode speed limit of 0.25 rad/s (a
tangential speed of 5 m/s at 20 m), round values of the order current instruments are
quoted at (an ATR field of view of 1-2 deg, lock mode up to a few m/s at 20 m), not those of
one datasheet: check your instrument's; servo rate, latency, gain and prediction time are not on datasheets and are
configurable.

`track` runs it on a simulated instrument and a scene target and returns a `TrackingStream`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import warnings
from typing import Dict, Optional

import numpy as np

from rtsceres.common import npz_files
from rtsceres.common.atomic_files import atomic_open
from rtsceres.common.limits import check_output_bytes
from rtsceres.motion.axis_dynamics import AxisDynamics, axis_pair
from rtsceres.motion.measurement_timing import EDM_MODES

__all__ = ["LOST", "LOCKED", "PREDICTING", "LOCK_STATES", "LockOn", "LockOnServo", "TrackingStream", "track"]

#: Lock states, as GeoCOM's MOT_ReadLockStatus reports them.
LOST, LOCKED, PREDICTING = 0, 1, 2
LOCK_STATES = {LOST: "lost", LOCKED: "locked", PREDICTING: "predicting"}


def _number(value, name: str, unit: str, *, positive: bool = True, upper: Optional[float] = None) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number ({unit}), got {value!r}") from None
    if not math.isfinite(x) or (x <= 0.0 if positive else x < 0.0) or (upper is not None and x > upper):
        bound = "positive" if positive else "non-negative"
        limit = f" and at most {upper}" if upper is not None else ""
        raise ValueError(f"{name} must be a {bound}, finite number{limit} ({unit}), got {value!r}")
    return x


@dataclasses.dataclass(frozen=True)
class LockOn:
    """The lock-on servo (module docstring): ``gain`` K (1/s), ``feedforward`` c (0..1),
    ``latency`` (s), ``servo_rate`` (Hz), ``max_speed`` (rad/s) and ``max_acceleration``
    (rad/s^2, None: the axes' own) of the lock mode (the axes' limits apply too),
    ``field_of_view`` (full angle of the ATR camera, rad) and ``prediction_time`` (s)."""

    gain: float = 5.0
    feedforward: float = 1.0
    latency: float = 0.05
    servo_rate: float = 20.0
    max_speed: float = 0.25
    max_acceleration: Optional[float] = None
    field_of_view: float = math.radians(1.5)
    prediction_time: float = 1.0

    def __post_init__(self):
        object.__setattr__(self, "gain", _number(self.gain, "gain", "1/s"))
        object.__setattr__(self, "feedforward", _number(self.feedforward, "feedforward", "fraction", positive=False, upper=1.0))
        object.__setattr__(self, "latency", _number(self.latency, "latency", "s", positive=False))
        object.__setattr__(self, "servo_rate", _number(self.servo_rate, "servo_rate", "Hz"))
        object.__setattr__(self, "max_speed", _number(self.max_speed, "max_speed", "rad/s"))
        if self.max_acceleration is not None:
            object.__setattr__(self, "max_acceleration", _number(self.max_acceleration, "max_acceleration", "rad/s^2"))
        object.__setattr__(self, "field_of_view", _number(self.field_of_view, "field_of_view", "rad", upper=math.pi / 2))
        object.__setattr__(self, "prediction_time", _number(self.prediction_time, "prediction_time", "s", positive=False))

    def steady_state_lag(self, rate: float) -> float:
        """The loop's error (rad) at a constant target rate `rate` (rad/s) within the limits:
        (1 - c) rate / K (module docstring)."""
        return (1.0 - self.feedforward) * float(rate) / self.gain


#: Memory per servo tick of `track`, bytes: the ticks, the target's positions and controls and
#: their unwrapped copies (numpy, ~100) and the servo loop's Python lists of floats (6 lists of
#: 8-byte pointers to 24-byte floats: ~200), with the samples picked from them; rounded up.
TRACK_BYTES_PER_TICK = 512

#: The fields of a `TrackingStream`, in file order, with their units.
STREAM_FIELDS: Dict[str, str] = {
    "t": "s",
    "phi": "rad",
    "theta": "rad",
    "distance": "m",
    "locked": "bool",
    "state": "0 lost / 1 locked / 2 predicting",
    "x": "m",
    "y": "m",
    "z": "m",
    "axis_phi": "rad",
    "axis_theta": "rad",
    "offset": "rad",
    "target_phi": "rad",
    "target_theta": "rad",
    "target_x": "m",
    "target_y": "m",
    "target_z": "m",
}


class TrackingStream:
    """The time-stamped stream of a tracking run, one sample per measurement, as numpy arrays:

    ``t`` (s), ``phi``, ``theta`` (the instrument's Hz and V readings, rad: to the prism, ATR
    corrected, while locked; the axes' otherwise; with the encoder noise), ``distance`` (m, EDM,
    NaN unless locked), ``locked`` (bool), ``state`` (`LOCK_STATES`), ``point`` (N, 3) (the
    measured point, F_EDM of the readings; NaN unless locked), ``axis_phi``, ``axis_theta``
    (where the axes are, noise-free), ``offset`` (the prism's angle from the line of sight, rad),
    ``target_phi``, ``target_theta`` (the controls that aim exactly at the prism) and
    ``target_xyz`` (N, 3) (the prism's true position). Plus ``target`` (its name) and
    ``field_of_view`` (rad, the ATR's full angle the lock was held within).

    ``save(path)`` writes ``.npz`` or ``.csv`` (by suffix; one column per `STREAM_FIELDS`);
    ``TrackingStream.load(path)`` reads either back exactly.
    """

    def __init__(self, target: str, *, field_of_view: float = math.radians(1.5), **arrays):
        self.target = str(target)
        self.field_of_view = float(field_of_view)
        n = np.asarray(arrays["t"]).shape[0]
        for name in STREAM_FIELDS:
            if name in ("x", "y", "z", "target_x", "target_y", "target_z"):
                continue
            a = np.asarray(arrays[name])
            if a.shape != (n,):
                raise ValueError(f"stream field {name!r} must have shape ({n},), got {a.shape}")
        self.t = np.asarray(arrays["t"], dtype=float)
        self.phi = np.asarray(arrays["phi"], dtype=float)
        self.theta = np.asarray(arrays["theta"], dtype=float)
        self.distance = np.asarray(arrays["distance"], dtype=float)
        self.locked = np.asarray(arrays["locked"], dtype=bool)
        self.state = np.asarray(arrays["state"], dtype=np.int8)
        self.point = np.asarray(arrays["point"], dtype=float).reshape(n, 3)
        self.axis_phi = np.asarray(arrays["axis_phi"], dtype=float)
        self.axis_theta = np.asarray(arrays["axis_theta"], dtype=float)
        self.offset = np.asarray(arrays["offset"], dtype=float)
        self.target_phi = np.asarray(arrays["target_phi"], dtype=float)
        self.target_theta = np.asarray(arrays["target_theta"], dtype=float)
        self.target_xyz = np.asarray(arrays["target_xyz"], dtype=float).reshape(n, 3)

    def __len__(self) -> int:
        return self.t.size

    def columns(self) -> Dict[str, np.ndarray]:
        """The fields of `STREAM_FIELDS` as 1-d arrays."""
        out = {}
        for name in STREAM_FIELDS:
            if name in ("x", "y", "z"):
                out[name] = self.point[:, "xyz".index(name)]
            elif name.startswith("target_") and name[-1] in "xyz" and len(name) == 8:
                out[name] = self.target_xyz[:, "xyz".index(name[-1])]
            else:
                out[name] = getattr(self, name)
        return out

    @property
    def lost_at(self) -> Optional[float]:
        """The time of the first sample not locked (None if locked throughout)."""
        k = np.flatnonzero(~self.locked)
        return float(self.t[k[0]]) if k.size else None

    def save(self, path, *, overwrite: bool = False) -> str:
        """Write the stream to `path` (.npz or .csv); refuses to replace a file unless `overwrite`."""
        path = os.fspath(path)
        suffix = os.path.splitext(path)[1].lower()
        if suffix not in (".npz", ".csv"):
            raise ValueError(f"a tracking stream is saved as .npz or .csv, got {path!r}")
        cols = self.columns()
        with atomic_open(path, overwrite=overwrite, binary=True, what="tracking stream") as f:
            if suffix == ".npz":
                np.savez(f, target=np.array(self.target), field_of_view=np.array(self.field_of_view), **cols)
            else:
                # the name as a JSON string: a comma, a quote or a line break in it reads back as itself
                header = ["# rtsceres tracking stream, format version: 1", f"# target: {json.dumps(self.target)}",
                          f"# field_of_view: {self.field_of_view!r}"]
                header += [f"# {k}: {u}" for k, u in STREAM_FIELDS.items()]
                f.write(("\n".join(header) + "\n" + ",".join(cols) + "\n").encode())
                table = np.column_stack([cols[k].astype(float) for k in cols])
                np.savetxt(f, table, delimiter=",", fmt="%.17g")
        return path

    @classmethod
    def load(cls, path) -> "TrackingStream":
        """The stream `save` wrote to `path` (.npz or .csv): ValueError, one line naming the file,
        for a truncated, damaged or foreign file; FileNotFoundError if there is none."""
        path = os.fspath(path)
        if path.lower().endswith(".npz"):
            z = npz_files.load_arrays(path, "a tracking stream")
            missing = [k for k in ("target", "field_of_view", *STREAM_FIELDS) if k not in z]
            if missing:
                raise ValueError(f"{path}: missing field(s) {', '.join(missing)}; not an rtsceres tracking stream")
            if z["target"].shape != () or z["target"].dtype.kind != "U":
                raise ValueError(f"{path}: field target must be the target's name (a string)")
            if z["field_of_view"].shape != () or z["field_of_view"].dtype.kind != "f":
                raise ValueError(f"{path}: field field_of_view must be a number (rad)")
            cols = {k: z[k] for k in STREAM_FIELDS}
            target, fov = str(z["target"]), float(z["field_of_view"])
        else:
            target, fov, cols = cls._read_csv(path)
        for name, column in cols.items():
            if column.ndim != 1 or column.dtype.kind not in "biuf":
                raise ValueError(f"{path}: field {name} must be a column of numbers, got shape {column.shape} of "
                                 f"{column.dtype}")
        try:
            point = np.column_stack([cols.pop("x"), cols.pop("y"), cols.pop("z")])
            target_xyz = np.column_stack([cols.pop("target_x"), cols.pop("target_y"), cols.pop("target_z")])
            cols["locked"] = np.asarray(cols["locked"]).astype(bool)
            return cls(target, field_of_view=fov, point=point, target_xyz=target_xyz, **cols)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None

    @staticmethod
    def _read_csv(path: str):
        target, fov, names, header_lines = None, math.radians(1.5), None, 0
        try:
            with open(path, encoding="utf-8-sig") as f:
                for line in f:
                    header_lines += 1
                    if line.startswith("# target: "):
                        value = line[len("# target: "):].rstrip("\r\n")
                        try:   # a JSON string; older files wrote the name as it is
                            target = json.loads(value) if value.startswith('"') else value
                        except ValueError:
                            raise ValueError(f"{path}: line {header_lines}: the target's name {value!r} is not a "
                                             "quoted string") from None
                    elif line.startswith("# field_of_view: "):
                        try:
                            fov = float(line[len("# field_of_view: "):])
                        except ValueError:
                            raise ValueError(f"{path}: line {header_lines}: field_of_view is not a number") from None
                    elif not line.startswith("#"):
                        names = line.strip().split(",")
                        break
                if target is None or names != list(STREAM_FIELDS):
                    raise ValueError(f"{path} is not an rtsceres tracking stream (its header or columns differ; "
                                     "expected '# target: ...' and the columns " + ",".join(STREAM_FIELDS) + ")")
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")   # an empty table: checked below
                        table = np.loadtxt(f, delimiter=",", ndmin=2)
                except ValueError as exc:
                    raise ValueError(f"{path}: a row after line {header_lines} is not {len(names)} numbers "
                                     f"({str(exc).splitlines()[0]}); truncated or damaged file") from None
        except UnicodeDecodeError as exc:
            raise ValueError(f"{path} is not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None
        if table.size == 0:
            table = np.zeros((0, len(names)))
        if table.shape[1] != len(names):
            raise ValueError(f"{path}: rows of {table.shape[1]} values, the header names {len(names)} columns")
        return target, fov, {k: table[:, i] for i, k in enumerate(names)}

    def __repr__(self) -> str:
        lost = self.lost_at
        span = f"{self.t[0]:.3f}..{self.t[-1]:.3f} s" if len(self) else "empty"
        return (f"TrackingStream({self.target!r}: {len(self)} samples, {span}, "
                f"{'locked throughout' if lost is None else f'lock lost at {lost:.3f} s'})")


class LockOnServo:
    """The lock-on loop (module docstring) as a state that runs on: ``run`` takes the target's
    controls at the next ticks and returns the axes, states and offsets at them; the axes, the
    commands in flight and the lock state carry over to the next call. It starts locked, the axes
    at (phi0, theta0) already moving at (rate_phi, rate_theta) (clamped to the limits)."""

    def __init__(self, lock: LockOn, speed: float, accel: float, phi0: float, theta0: float,
                 rate_phi: float = 0.0, rate_theta: float = 0.0):
        self.lock, self.speed, self.accel = lock, float(speed), float(accel)
        self.h = h = 1.0 / lock.servo_rate
        self.m = m = int(math.floor(lock.latency / h + 1e-9))
        f = lock.latency - m * h
        self.f = 0.0 if f < 1e-12 * h else f
        self.uh = max(-speed, min(speed, float(rate_phi)))
        self.uv = max(-speed, min(speed, float(rate_theta)))
        # commands in flight, oldest first: the last m + 2 commands u_{k-m-1} .. u_k
        self.queue_h, self.queue_v = [self.uh] * (m + 2), [self.uv] * (m + 2)
        self.ph, self.pv = float(phi0), float(theta0)
        self.yh_prev, self.yv_prev = self.ph - self.uh * h, self.pv - self.uv * h
        self.state, self.ticks, self.predicting_since = LOCKED, 0, 0

    def run(self, target_phi, target_theta, sin_theta, visible=None):
        """Axis positions (before each tick's command), states and offsets at the given ticks
        (lists of the target's controls, unwrapped, and sin of its zenith angle). `visible`: a
        list of bools, False where the ATR cannot see the prism (something stands in front of
        it): no fix that tick, as if it were out of the field of view. Scalar Python on lists: the
        loop is sequential (limits, state changes)."""
        n = len(target_phi)
        h, m, f = self.h, self.m, self.f
        g = h - f
        lock, speed = self.lock, self.speed
        K, c, half_fov, du = lock.gain, lock.feedforward, 0.5 * lock.field_of_view, self.accel * h
        prediction_ticks = lock.prediction_time / h
        queue_h, queue_v = self.queue_h, self.queue_v
        uh, uv, ph, pv = self.uh, self.uv, self.ph, self.pv
        yh_prev, yv_prev = self.yh_prev, self.yv_prev
        state, since, k0 = self.state, self.predicting_since, self.ticks
        out_h, out_v, out_s, out_o = [0.0] * n, [0.0] * n, [0] * n, [0.0] * n
        sqrt = math.sqrt
        for k in range(n):
            yh, yv = target_phi[k], target_theta[k]
            eh, ev = yh - ph, yv - pv
            sh = eh * sin_theta[k]
            offset = sqrt(sh * sh + ev * ev)
            if visible is not None and not visible[k]:
                offset = math.inf   # hidden: the ATR has no fix
            if state == LOCKED:
                if offset > half_fov:
                    state, since = PREDICTING, k0 + k
            elif state == PREDICTING:
                if offset <= half_fov:
                    state = LOCKED
                elif k0 + k - since >= prediction_ticks - 1e-9:
                    state = LOST
            out_h[k], out_v[k], out_s[k], out_o[k] = ph, pv, state, offset
            if state == LOCKED:
                wh = K * eh + c * (yh - yh_prev) / h
                wv = K * ev + c * (yv - yv_prev) / h
            elif state == PREDICTING:
                wh, wv = uh, uv
            else:
                wh = wv = 0.0
            yh_prev, yv_prev = yh, yv
            # speed, then acceleration limits
            wh = speed if wh > speed else (-speed if wh < -speed else wh)
            wv = speed if wv > speed else (-speed if wv < -speed else wv)
            uh = uh + du if wh > uh + du else (uh - du if wh < uh - du else wh)
            uv = uv + du if wv > uv + du else (uv - du if wv < uv - du else wv)
            queue_h.append(uh)
            queue_v.append(uv)
            # over [t_k, t_k + h): u_{k-m-1} until t_k + f, then u_{k-m}
            ph += f * queue_h[-(m + 2)] + g * queue_h[-(m + 1)]
            pv += f * queue_v[-(m + 2)] + g * queue_v[-(m + 1)]
            if len(queue_h) > 4 * m + 64:  # keep the queue short
                del queue_h[: -(m + 2)], queue_v[: -(m + 2)]
        self.uh, self.uv, self.ph, self.pv = uh, uv, ph, pv
        self.yh_prev, self.yv_prev = yh_prev, yv_prev
        self.state, self.predicting_since, self.ticks = state, since, k0 + n
        return out_h, out_v, out_s, out_o


def _kinematic_model(driver):
    model = getattr(driver, "truth", None)
    if model is None:
        model = driver.model
    return model


def track(driver, target, duration: float, rate: float = 20.0, *, lock: Optional[LockOn] = None,
          dynamics=None, edm_mode: str = "rapid_tracking") -> TrackingStream:
    """Lock on to the scene target `target` (a name) and track it for `duration` seconds, measuring
    `rate` times a second; returns the `TrackingStream` (module docstring for the servo loop).

    The instrument locks in at its current time: it points at the prism (its own aiming, in the
    current face) and already follows it at its current angular rate (within the limits). `lock` configures the servo (`LockOn`); the axes' limits
    are `dynamics` (an `AxisDynamics` or a (Hz, V) pair), by default the driver's own, else
    `AxisDynamics.typical()`. `edm_mode` (`rtsceres.motion.measurement_timing.EDM_MODES`) bounds the
    rate. Readings carry the driver's noise (one seeded generator: a run is reproducible). The
    servo rate must be a whole multiple of `rate`. The driver's clock moves on by `duration`
    (rounded up to whole servo ticks) and its axes stop where they are then."""
    lock = LockOn() if lock is None else lock
    if not isinstance(lock, LockOn):
        raise ValueError(f"lock must be an rtsceres.motion.tracking.LockOn, got {type(lock).__name__}")
    duration = _number(duration, "duration", "s")
    rate = _number(rate, "rate", "Hz")
    if edm_mode not in EDM_MODES:
        raise ValueError(f"unknown EDM mode {edm_mode!r}; use one of {', '.join(map(repr, EDM_MODES))}")
    if rate > EDM_MODES[edm_mode].rate * (1.0 + 1e-9):
        raise ValueError(f"rate {rate} Hz exceeds the {edm_mode!r} EDM mode's {EDM_MODES[edm_mode].rate:g} Hz; "
                         "lower the rate or pick a faster mode")
    ratio = lock.servo_rate / rate
    decimation = int(round(ratio))
    if decimation < 1 or abs(ratio - decimation) > 1e-9 * ratio:
        raise ValueError(f"the servo rate ({lock.servo_rate:g} Hz) must be a whole multiple of the rate ({rate:g} Hz)")
    if dynamics is None:
        dynamics = driver.dynamics or AxisDynamics.typical()
    hz_dyn, v_dyn = axis_pair(dynamics)
    speed = min(lock.max_speed, hz_dyn.max_speed, v_dyn.max_speed)
    accel = min(hz_dyn.max_acceleration, v_dyn.max_acceleration)
    if lock.max_acceleration is not None:
        accel = min(accel, lock.max_acceleration)

    t0 = driver.time
    h = 1.0 / lock.servo_rate
    # before anything is allocated: the run holds every servo tick (duration x servo rate of them)
    check_output_bytes(duration * lock.servo_rate + 1, TRACK_BYTES_PER_TICK, f"tracking for {duration:g} s",
                       "track for a shorter duration (in parts: the driver's clock and axes carry over)")
    n_samples = int(math.floor(duration * rate + 1e-9))
    if n_samples < 1:
        raise ValueError(f"duration {duration} s at {rate} Hz gives no sample; track for at least 1 / rate")
    # ticks to the end of the run (the last sample's tick and, the servo running on, up to t0 + duration)
    n_ticks = max((n_samples - 1) * decimation + 1, int(math.ceil(duration * lock.servo_rate - 1e-9)))
    ticks = t0 + h * np.arange(n_ticks)
    name, _ = driver.scene.resolve(target, t0)
    if name is None:
        raise ValueError("track follows a scene target: pass its name")
    xyz = driver.scene[name].at(ticks) if driver.scene[name].moving else np.tile(driver.scene[name].xyz, (n_ticks, 1))
    face = driver.face
    aim_phi, aim_theta, aim_distance = driver._aim(xyz, face)
    target_phi, target_theta = np.unwrap(aim_phi), np.unwrap(aim_theta)
    phi_list, theta_list = target_phi.tolist(), target_theta.tolist()
    # locked in already following the prism: at its current rate (first difference of its controls)
    rates = ((phi_list[1] - phi_list[0]) / h, (theta_list[1] - theta_list[0]) / h) if n_ticks > 1 else (0.0, 0.0)
    servo = LockOnServo(lock, speed, accel, phi_list[0], theta_list[0], *rates)
    # the ATR sees the prism only where no surface of the scene stands in front of it
    hidden = driver._hidden(aim_phi, aim_theta, xyz) if hasattr(driver, "_hidden") else np.zeros(n_ticks, bool)
    axis_h, axis_v, states, offsets = servo.run(phi_list, theta_list, np.abs(np.sin(target_theta)).tolist(),
                                                visible=None if not hidden.any() else (~hidden).tolist())
    ph, pv = servo.ph, servo.pv
    pick = slice(0, (n_samples - 1) * decimation + 1, decimation)
    t = ticks[pick]
    axis_h, axis_v = np.asarray(axis_h)[pick], np.asarray(axis_v)[pick]
    state = np.asarray(states, dtype=np.int8)[pick]
    offset = np.asarray(offsets)[pick]
    target_phi, target_theta, distance = target_phi[pick], target_theta[pick], np.asarray(aim_distance)[pick]
    locked = state == LOCKED
    # readings: to the prism (ATR corrected) while locked, else where the axes point; then noise
    hz = np.where(locked, target_phi, axis_h)
    v = np.where(locked, target_theta, axis_v)
    hz, v, distance = driver._measurement_noise(hz, v, distance)
    hz, v = np.mod(hz, 2.0 * math.pi), np.mod(v, 2.0 * math.pi)
    distance = np.where(locked, distance, np.nan)
    point = np.full((t.size, 3), np.nan)
    if np.any(locked):
        point[locked] = _kinematic_model(driver).edm_point(hz[locked], v[locked], distance[locked], tool="edm")
    driver._end_tracking(t0 + n_ticks * h, ph, pv)
    return TrackingStream(
        name, field_of_view=lock.field_of_view, t=t, phi=hz, theta=v, distance=distance, locked=locked, state=state, point=point,
        axis_phi=np.mod(axis_h, 2.0 * math.pi), axis_theta=np.mod(axis_v, 2.0 * math.pi), offset=offset,
        target_phi=np.mod(target_phi, 2.0 * math.pi), target_theta=np.mod(target_theta, 2.0 * math.pi),
        target_xyz=xyz[pick],
    )

