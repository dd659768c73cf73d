"""Tire-mark observations: the CSV format, its validation, and synthetic marks.

A mark file is CSV with a header ``wheel,s,deposit`` and an optional ``sigma`` column:

* ``wheel``: one of FL, FR, RL, RR, or the US names LF, RF, LR, RR, in any case (a wheel
  may be missing: its mark was not visible);
* ``s``: metres along that wheel's own path from the braking onset, ≥ 0 and strictly
  increasing within a wheel;
* ``deposit``: rubber laid per metre [kg/m] (or intensity in any linear unit, for
  relative-mode fits), ≥ 0; rows past the visible end of a mark carry 0: the end of a
  mark is evidence;
* ``sigma``: standard deviation of ``deposit`` (same unit), > 0.

Blank lines and lines starting with ``#`` are comments. Every other line is a row and
nothing is silently dropped: :func:`load_marks` refuses a bad file naming the line.

Observation operator. A reading at ``s`` is modelled as the mean deposit over its
measurement cell, the stretch of path closer to ``s`` than to the neighbouring readings of
the same wheel (the first cell starts at max(0, s₀ − Δ₀/2), the last ends half a spacing
past the last reading; a lone reading gets a 0.1 m cell). The cell mean is computed from
the cumulative deposit ∫λ ds along the wheel's path (trapezoid over the simulation
samples), so it is continuous and piecewise smooth in the manoeuvre: as the simulated
mark's end moves through a cell the prediction changes in proportion, which gives the fit
a usable derivative for the mark length (a point sample of the abrupt end would not).
With readings every few decimetres the cell mean and the point value differ only where
the deposit curves, and :func:`synthesize` uses the very same operator as the fit.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os

import jax
import jax.numpy as jnp
import numpy as np

import twqd_jax as tj

WHEELS = tj.WHEELS  # FL, FR, RL, RR: the order of the engine's per-wheel arrays
DEFAULT_DT = tj.DEFAULT_DT  # s: the fit's RK4 step, the engine's (docs/model.md §7.1, §8.15)
LONE_CELL = 0.1  # m, measurement cell of a wheel observed at a single distance
REQUIRED_COLUMNS = ("wheel", "s", "deposit")
OPTIONAL_COLUMNS = ("sigma",)


@dataclasses.dataclass(frozen=True)
class MarkObservation:
    """Measured (or synthetic) mark intensity along each observed wheel's path.

    Rows are grouped by wheel in the order FL, FR, RL, RR and sorted by ``s`` within a
    wheel. All arrays have shape (m,), m = number of readings.

    Attributes:
        wheel: (m,) int wheel index 0…3 (FL, FR, RL, RR).
        s: (m,) distance along the wheel's path from the braking onset [m].
        deposit: (m,) rubber per metre [kg/m] (any linear unit in relative mode).
        sigma: (m,) standard deviation of ``deposit`` (same unit), or ``None``.
        source: where the data came from (a file path or a description).
    """

    wheel: np.ndarray
    s: np.ndarray
    deposit: np.ndarray
    sigma: np.ndarray | None = None
    source: str = ""

    def __post_init__(self):
        wheel = np.asarray(self.wheel, dtype=int).reshape(-1)
        s = np.asarray(self.s, dtype=float).reshape(-1)
        dep = np.asarray(self.deposit, dtype=float).reshape(-1)
        m = wheel.size
        if m == 0:
            raise ValueError("a MarkObservation needs at least one reading")
        if s.shape != (m,) or dep.shape != (m,):
            raise ValueError(
                f"wheel, s and deposit must have the same length, got {m}, {s.size}, {dep.size}"
            )
        if np.any((wheel < 0) | (wheel > 3)):
            raise ValueError("wheel indices must be 0..3 (FL, FR, RL, RR)")
        if not (np.all(np.isfinite(s)) and np.all(np.isfinite(dep))):
            raise ValueError("s and deposit must be finite")
        if np.any(s < 0) or np.any(dep < 0):
            raise ValueError("s [m] and deposit must be ≥ 0")
        sig = None
        if self.sigma is not None:
            sig = np.asarray(self.sigma, dtype=float).reshape(-1)
            if sig.shape != (m,) or not np.all(np.isfinite(sig)) or np.any(sig <= 0):
                raise ValueError(f"sigma must be {m} positive finite numbers")
        order = np.lexsort((s, wheel))
        wheel, s, dep = wheel[order], s[order], dep[order]
        sig = None if sig is None else sig[order]
        for w in np.unique(wheel):
            sw = s[wheel == w]
            if np.any(np.diff(sw) <= 0):
                raise ValueError(f"s must be strictly increasing within wheel {WHEELS[w]}")
        object.__setattr__(self, "wheel", wheel)
        object.__setattr__(self, "s", s)
        object.__setattr__(self, "deposit", dep)
        object.__setattr__(self, "sigma", sig)

    @property
    def n(self) -> int:
        """Number of readings m."""
        return int(self.wheel.size)

    @property
    def wheels(self) -> tuple:
        """Names of the observed wheels, in the order FL, FR, RL, RR."""
        return tuple(WHEELS[w] for w in np.unique(self.wheel))

    def for_wheel(self, name: str):
        """(s [m], deposit, sigma or None) of one wheel, each (k,)."""
        w = _wheel_index(name, "wheel")
        sel = self.wheel == w
        sig = None if self.sigma is None else self.sigma[sel]
        return self.s[sel], self.deposit[sel], sig

    def select(self, wheels) -> MarkObservation:
        """The observation restricted to ``wheels`` (names, e.g. ``("RL",)``)."""
        idx = [_wheel_index(w, "wheels") for w in wheels]
        sel = np.isin(self.wheel, idx)
        if not np.any(sel):
            raise ValueError(f"wheels {tuple(wheels)} select no reading; observed: {self.wheels}")
        return MarkObservation(
            self.wheel[sel], self.s[sel], self.deposit[sel],
            None if self.sigma is None else self.sigma[sel], self.source,
        )  # fmt: skip

    def mark_lengths(self, fraction: float = tj.MARK_VISIBILITY) -> dict:
        """Visible length of each observed wheel's mark [m] (docs/model.md §8).

        A reading is visible by the engine's rule (:func:`twqd_jax.mark_visible`): its
        deposit exceeds ``fraction`` (default :data:`twqd_jax.MARK_VISIBILITY`, 5%) of the
        largest deposit of the file. The mark ends midway between the last visible reading
        and the next one; at the last reading if none follows.
        """
        peak = float(np.max(self.deposit))
        out = {}
        for name in self.wheels:
            s, d, _ = self.for_wheel(name)
            vis = np.nonzero(tj.mark_visible(d, peak, fraction))[0]
            if vis.size == 0:
                out[name] = 0.0
            else:
                k = int(vis[-1])
                out[name] = float(0.5 * (s[k] + s[k + 1])) if k + 1 < s.size else float(s[k])
        return out

    def cell_edges(self):
        """Lower and upper edge of each reading's measurement cell [m], each (m,)."""
        lo = np.empty(self.n)
        hi = np.empty(self.n)
        for w in np.unique(self.wheel):
            idx = np.nonzero(self.wheel == w)[0]
            s = self.s[idx]
            if s.size == 1:
                a, b = s - 0.5 * LONE_CELL, s + 0.5 * LONE_CELL
            else:
                mid = 0.5 * (s[1:] + s[:-1])
                a = np.concatenate([[s[0] - 0.5 * (s[1] - s[0])], mid])
                b = np.concatenate([mid, [s[-1] + 0.5 * (s[-1] - s[-2])]])
            lo[idx] = np.maximum(a, 0.0)
            hi[idx] = b
        return lo, hi

    def to_csv(self, path) -> None:
        """Write the observation in the format :func:`load_marks` reads (17 significant
        digits, so a round trip is exact)."""
        with open(path, "w", newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(["wheel", "s", "deposit"] + (["sigma"] if self.sigma is not None else []))
            for i in range(self.n):
                row = [WHEELS[self.wheel[i]], repr(float(self.s[i])), repr(float(self.deposit[i]))]
                if self.sigma is not None:
                    row.append(repr(float(self.sigma[i])))
                wr.writerow(row)


def _wheel_index(name, arg) -> int:
    return tj.wheel_index(name, arg)  # FL/FR/RL/RR or the US LF/RF/LR/RR, any case


class _Refusal(ValueError):
    pass


def load_marks(path) -> MarkObservation:
    """Read and validate a mark file (format in the module docstring).

    Args:
        path: CSV file with columns ``wheel,s,deposit`` and optionally ``sigma``.

    Returns:
        :class:`MarkObservation`.

    Raises:
        ValueError: naming the file, the line and the reason, for a missing or unknown
            column, an unknown wheel, a number that does not parse or is NaN/infinite, a
            negative ``s``, an ``s`` not increasing within its wheel, a negative deposit, a
            sigma that is not positive, a row with the wrong number of fields, or a file
            with no readings.
    """
    path = os.fspath(path)
    with open(path, newline="", encoding="utf-8-sig") as fh:
        lines = fh.read().splitlines()
    where = f"mark file {path}"
    header, header_line = None, 0
    rows = []
    for lineno, line in enumerate(lines, start=1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        fields = [f.strip() for f in next(csv.reader([line]))]
        if header is None:
            header, header_line = [f.lower() for f in fields], lineno
            continue
        rows.append((lineno, fields))
    if header is None:
        raise ValueError(f"{where}: empty file (expected a header line 'wheel,s,deposit')")
    for col in REQUIRED_COLUMNS:
        if col not in header:
            raise ValueError(
                f"{where}, line {header_line}: missing column {col!r} "
                f"(header must contain wheel, s, deposit and optionally sigma; got {','.join(header)})"
            )
    for col in header:
        if col not in REQUIRED_COLUMNS + OPTIONAL_COLUMNS:
            raise ValueError(
                f"{where}, line {header_line}: unknown column {col!r} "
                f"(allowed: wheel, s, deposit, sigma)"
            )
    if len(set(header)) != len(header):
        raise ValueError(f"{where}, line {header_line}: repeated column name in header")
    if not rows:
        raise ValueError(f"{where}: empty file (a header but no readings)")
    col = {c: header.index(c) for c in header}
    has_sigma = "sigma" in col
    wheel, s, dep, sig = [], [], [], []
    last_s = {}
    for lineno, fields in rows:
        at = f"{where}, line {lineno}"
        if len(fields) != len(header):
            raise ValueError(f"{at}: expected {len(header)} fields, got {len(fields)}")
        name = tj.wheel_name(fields[col["wheel"]], at)

        def number(c):
            raw = fields[col[c]]
            try:
                x = float(raw)
            except ValueError:
                raise ValueError(f"{at}: {c} {raw!r} is not a number") from None
            if math.isnan(x):
                raise ValueError(f"{at}: {c} is NaN")
            if math.isinf(x):
                raise ValueError(f"{at}: {c} is infinite")
            return x

        sv, dv = number("s"), number("deposit")
        if sv < 0:
            raise ValueError(f"{at}: negative s = {sv} m (distances start at the braking onset)")
        if name in last_s and sv <= last_s[name]:
            raise ValueError(
                f"{at}: s = {sv} m does not increase within wheel {name} "
                f"(previous reading at {last_s[name]} m)"
            )
        if dv < 0:
            raise ValueError(f"{at}: negative deposit = {dv}")
        if has_sigma:
            gv = number("sigma")
            if gv < 0:
                raise ValueError(f"{at}: negative sigma = {gv}")
            if gv == 0:
                raise ValueError(f"{at}: sigma = 0 (a standard deviation must be positive)")
            sig.append(gv)
        last_s[name] = sv
        wheel.append(WHEELS.index(name))
        s.append(sv)
        dep.append(dv)
    return MarkObservation(
        np.array(wheel), np.array(s), np.array(dep), np.array(sig) if has_sigma else None, path
    )


# ---------------------------------------------------------------------------------------
# the observation operator (shared by synthesize and the fit)
# ---------------------------------------------------------------------------------------
def cumulative_deposit(path_length, deposit):
    """Cumulative deposit ∫λ ds along each wheel's path [kg], shape (n, 4).

    Args:
        path_length: (n, 4) wheel path length [m] (non-decreasing in time).
        deposit: (n, 4) deposit per metre [kg/m] at the same samples.
    """
    ds = path_length[1:] - path_length[:-1]
    inc = 0.5 * (deposit[1:] + deposit[:-1]) * ds
    zero = jnp.zeros_like(inc[:1])
    return jnp.concatenate([zero, jnp.cumsum(inc, axis=0)], axis=0)


def cell_means(path_length, deposit, wheel, lo, hi):
    """Mean simulated deposit over each measurement cell [kg/m], shape (m,).

    Args:
        path_length, deposit: (n, 4) series of one run (see :func:`cumulative_deposit`).
        wheel: (m,) int wheel index of each reading.
        lo, hi: (m,) cell edges [m] (:meth:`MarkObservation.cell_edges`), hi > lo.

    Cells beyond the end of the simulated path see no further deposit (the cumulative
    deposit is held at its final value), so a cell past the mark's end predicts 0.
    """
    cum = cumulative_deposit(path_length, deposit)
    edges = jnp.concatenate([lo, hi])

    def one(w):
        return jnp.interp(edges, path_length[:, w], cum[:, w])

    at = jnp.stack([one(w) for w in range(4)], axis=0)  # (4, 2m)
    m = lo.shape[0]
    wheel2 = jnp.concatenate([wheel, wheel])
    vals = jnp.take_along_axis(at, wheel2[None, :], axis=0)[0]
    return (vals[m:] - vals[:m]) / (hi - lo)


def synthesize(params, maneuver, s, *, noise=0.0, key=None, dt=None, wheels=None,
               sigma=False, correlation=0.0) -> MarkObservation:  # fmt: skip
    """Synthetic mark readings from the forward model.

    The manoeuvre is simulated with :func:`twqd_jax.simulate` (horizon long enough to
    stop) and each reading is the mean deposit over its measurement cell (module
    docstring), optionally with multiplicative Gaussian noise
    ``deposit · (1 + noise · ε)``, ε ~ N(0, 1), floored at 0.

    Args:
        params: :class:`twqd_jax.Params`.
        maneuver: :class:`twqd_jax.Maneuver` (concrete values; constant inputs or
            :class:`twqd_jax.Profile` histories, with or without ``anti_lock``).
        s: distances [m] along each wheel's path, ≥ 0 and strictly increasing: a 1-D
            array used for every wheel in ``wheels``, or a dict ``{"FL": array, ...}``.
        noise: relative standard deviation of the multiplicative noise, in [0, 1).
        key: ``jax.random`` key for the noise (default ``jax.random.PRNGKey(0)``).
        dt: integration step [s] (default :data:`DEFAULT_DT` = 5 ms, the step the fit uses,
            so that noise-free data are reproduced exactly).
        wheels: names of the observed wheels when ``s`` is an array (default all four).
        sigma: if true, also record ``sigma = noise · deposit`` (plus 1% of the peak, so
            that it is positive) in the ``sigma`` column.
        correlation: correlation ρ of the noise between neighbouring readings of one
            wheel, in [0, 1): ε follows an AR(1) along each mark, ε_i = ρ ε_{i−1} +
            √(1 − ρ²) ξ_i (measured intensity errors usually are correlated: lighting,
            the surface, the scanner's calibration drift).

    Returns:
        :class:`MarkObservation` with ``source`` describing the manoeuvre.

    Example:
        >>> import numpy as np, twqd_jax as tj
        >>> obs = synthesize(tj.default_params(), tj.Maneuver(15.0, 0.0, 600.0, 400.0),
        ...                  np.arange(0.0, 25.0, 0.5))
        >>> obs.wheels
        ('FL', 'FR', 'RL', 'RR')
    """
    dt = DEFAULT_DT if dt is None else float(dt)
    if not (0.0 <= float(noise) < 1.0):
        raise ValueError(f"noise must be a relative standard deviation in [0, 1), got {noise}")
    if isinstance(s, dict):
        per = {tj.wheel_name(w, "s"): np.asarray(v, dtype=float).reshape(-1) for w, v in s.items()}
    else:
        arr = np.asarray(s, dtype=float).reshape(-1)
        names = WHEELS if wheels is None else tuple(tj.wheel_name(w, "wheels") for w in wheels)
        per = {w: arr for w in names}
    for w, v in per.items():
        if v.size == 0 or not np.all(np.isfinite(v)) or np.any(v < 0) or np.any(np.diff(v) <= 0):
            raise ValueError(f"s for wheel {w} must be finite, ≥ 0 m and strictly increasing")
    wheel = np.concatenate([np.full(v.size, WHEELS.index(w)) for w, v in per.items()])
    ss = np.concatenate(list(per.values()))
    proto = MarkObservation(wheel, ss, np.zeros_like(ss))
    lo, hi = proto.cell_edges()
    traj = tj.simulate(params, maneuver, dt=dt, duration=tj.default_duration(params, maneuver))
    dtype = traj.deposit.dtype
    f = np.asarray(
        _cell_means_jit(
            traj.path_length, traj.deposit, jnp.asarray(proto.wheel),
            jnp.asarray(lo, dtype), jnp.asarray(hi, dtype),
        )
    )  # fmt: skip
    f = np.maximum(f, 0.0)  # a cell past the end can come out at −1e-22 from rounding
    y = f
    if noise > 0:
        key = jax.random.PRNGKey(0) if key is None else key
        eps = np.array(jax.random.normal(key, f.shape, dtype=dtype))
        rho = float(correlation)
        if not (0.0 <= rho < 1.0):
            raise ValueError(f"correlation must be in [0, 1), got {correlation}")
        if rho > 0:
            for i in range(1, eps.size):
                if proto.wheel[i] == proto.wheel[i - 1]:
                    eps[i] = rho * eps[i - 1] + np.sqrt(1.0 - rho * rho) * eps[i]
        y = np.maximum(f * (1.0 + float(noise) * eps), 0.0)
    sig = None
    if sigma:
        sig = float(noise) * f + 0.01 * float(np.max(f)) + 1e-300
    src = (
        f"synthetic: v0={float(maneuver.v0)} m/s, steering={_describe(maneuver.steering_wheel_angle)} "
        f"rad, brakes={_describe(maneuver.brake_torque_front)}/"
        f"{_describe(maneuver.brake_torque_rear)} N m"
        + (", anti-lock" if bool(getattr(maneuver, "anti_lock", False)) else "")
        + f", noise={float(noise)}" + (f" (AR(1) rho={float(correlation)})" if correlation else "")
        + f", dt={dt} s"
    )
    return MarkObservation(proto.wheel, proto.s, y, sig, src)


def _describe(x) -> str:
    """A manoeuvre input for the source line: a number, or a history as its knots."""
    if isinstance(x, tj.Profile):
        pts = ", ".join(f"{float(t):g} s: {float(v):g}" for t, v in zip(x.times, x.values))
        return f"history({pts})"
    return f"{float(x)}"


_cell_means_jit = jax.jit(cell_means)
