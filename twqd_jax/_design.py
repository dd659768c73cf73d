"""Designs of scenarios (docs/model.md §9): the grid, random designs and the one Latin
hypercube of the package (also the reconstruction's start design), and parameter leaves
named by path (``"road.mu_scale"``) for batching parameters alongside manoeuvres."""

from __future__ import annotations

import difflib
import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np

from ._inputs import Profile
from ._maneuver import MANEUVER_FIELDS, REFERENCE_MANEUVER, Maneuver
from ._pytree import field_names


def latin_hypercube(rng: np.random.Generator, n: int, d: int, *, jitter=(0.0, 1.0)) -> np.ndarray:
    """Latin-hypercube design in [0, 1]^d, shape (n, d).

    Each axis is split into ``n`` equal strata with one point per stratum, the strata
    shuffled independently per axis; within its stratum a point sits at a uniform fraction
    in ``jitter`` (``(0, 1)``: anywhere; ``(0.2, 0.8)``: away from the stratum edges).
    Axes are drawn in order, each as one permutation followed by ``n`` uniforms, so the
    first ``d`` axes of a wider design from the same ``rng`` state are the same.

    Args:
        rng: NumPy ``Generator`` (e.g. ``np.random.default_rng(seed)``).
        n: number of points (≥ 1).  d: number of axes (≥ 1).
        jitter: (low, high) within [0, 1], position range inside a stratum.
    """
    lo, hi = (float(x) for x in jitter)
    if not (0.0 <= lo <= hi <= 1.0):
        raise ValueError(f"jitter must satisfy 0 <= low <= high <= 1, got {jitter}")
    out = np.empty((int(n), int(d)))
    for j in range(int(d)):
        perm = rng.permutation(int(n))
        out[:, j] = (perm + lo + (hi - lo) * rng.random(int(n))) / n
    return out


def leaf_paths(params) -> tuple[str, ...]:
    """Every array leaf of ``params`` as ``"group.field"`` (e.g. ``"road.mu_scale"``)."""
    out = []
    for g in field_names(params):
        group = getattr(params, g)
        for f in field_names(group):
            if f != "model":
                out.append(f"{g}.{f}")
    return tuple(out)


def _split_path(params, path: str):
    parts = str(path).split(".")
    paths = leaf_paths(params)
    if len(parts) != 2 or path not in paths:
        close = difflib.get_close_matches(str(path), paths, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(
            f"unknown parameter leaf {path!r}; use 'group.field', e.g. 'road.mu_scale'{hint}"
        )
    return parts


def get_leaf(params, path: str):
    """The leaf of ``params`` at ``path`` (``"rubber.wear_a"``)."""
    g, f = _split_path(params, path)
    return getattr(getattr(params, g), f)


def with_leaves(params, leaves: dict):
    """``params`` with the leaves named by path replaced (values may be batched (N,) arrays).

    Example:
        >>> import twqd_jax as tj
        >>> p = with_leaves(tj.default_params(), {"road.mu_scale": [0.8, 1.0]})
        >>> p.road.mu_scale.shape
        (2,)
    """
    dtype = jnp.result_type(params.vehicle.m)
    groups = {}
    for path, value in leaves.items():
        g, f = _split_path(params, path)
        groups.setdefault(g, {})[f] = (
            value if isinstance(value, jax.core.Tracer) else jnp.asarray(value, dtype=dtype)
        )
    return params.replace(**{g: getattr(params, g).replace(**ch) for g, ch in groups.items()})


def stack_params(param_list):
    """Stack several :class:`~twqd_jax.Params` (same friction model) into batched leaves,
    e.g. the three road presets of the paper's road sweep; leaves equal in every member
    stay scalars, so only what differs is batched."""
    param_list = list(param_list)
    if not param_list:
        raise ValueError("stack_params needs at least one Params")
    models = {p.road.model for p in param_list}
    if len(models) != 1:
        raise ValueError(f"stack_params: all members must share one friction model, got {models}")

    def stack(*xs):
        arr = np.stack([np.asarray(x) for x in xs])
        return xs[0] if np.all(arr == arr[0]) else jnp.asarray(arr)

    return jax.tree_util.tree_map(stack, *param_list)


def profile_level(values) -> np.ndarray:
    """The level of a history: its knot value of largest magnitude, sign kept (the first
    such knot), along the last axis of ``values`` [the field's unit] — what a design's
    number for a :class:`~twqd_jax.Profile` field sets (:func:`grid`), and what a sweep's
    table reports in that field's column. For a constant input the constant itself."""
    v = np.asarray(values)
    i = np.argmax(np.abs(v), axis=-1)
    return np.take_along_axis(v, i[..., None], axis=-1)[..., 0]


def _profile_column(name: str, profile: Profile, levels, n: int) -> Profile:
    """The field ``name`` of a design whose base is ``profile``: the Profile itself
    (shared by every scenario) when the design does not vary the field, else one history
    per scenario, the base's shape at each level of ``levels`` (N,) [the field's unit]:
    values_i = (base values / base level) · level_i, the times the base's."""
    times = np.asarray(profile.times, dtype=float)
    values = np.asarray(profile.values, dtype=float)
    if times.ndim != 1 or values.ndim != 1 or times.shape != values.shape:
        raise ValueError(
            f"base.{name}: a design shares or scales one Profile (times and values of "
            f"shape (k,)), got times {times.shape} and values {values.shape}; to run one "
            f"history per scenario pass a batch of Profiles (values (N, k)) to sweep directly"
        )
    if levels is None:
        return Profile(times, values)
    ref = float(profile_level(values))
    if ref == 0.0:
        raise ValueError(
            f"{name}: a design number for a Profile field sets the history's level (its "
            f"value of largest magnitude), but base.{name} is 0 at every knot, so it has no "
            f"shape to scale; give base.{name} a nonzero history, or pass a batch of "
            f"Profiles (values (N, k)) to sweep directly"
        )
    shape = values / ref  # exactly 1 at the level's knot: each row's level is its number
    lv = np.broadcast_to(np.asarray(levels, dtype=float), (n,))
    return Profile(times, lv[:, None] * shape[None, :])


def _maneuver_from_columns(cols: dict, base, n: int) -> Maneuver:
    anti_lock = False
    if base is None:
        base = dict(REFERENCE_MANEUVER)
    elif isinstance(base, Maneuver):
        anti_lock = base.anti_lock
        base = {f: getattr(base, f) for f in MANEUVER_FIELDS}
    else:
        base = dict(base)
        anti_lock = base.pop("anti_lock", False)
    fields = {}
    for f in MANEUVER_FIELDS:
        if isinstance(base[f], Profile):
            fields[f] = _profile_column(f, base[f], cols.get(f), n)
            continue
        x = np.asarray(cols[f], dtype=float) if f in cols else np.asarray(base[f], dtype=float)
        fields[f] = np.broadcast_to(x, (n,)).copy()
    return Maneuver(**fields, anti_lock=anti_lock)


def _split_design(cols: dict, params, base, n):
    man_cols = {k: v for k, v in cols.items() if k in MANEUVER_FIELDS}
    par_cols = {k: v for k, v in cols.items() if k not in MANEUVER_FIELDS}
    if par_cols and params is None:
        bad = ", ".join(sorted(par_cols))
        raise ValueError(
            f"unknown Maneuver field(s) {bad}; Maneuver fields are {', '.join(MANEUVER_FIELDS)}"
            " (to vary parameter leaves such as 'road.mu_scale' pass params=)"
        )
    maneuver = _maneuver_from_columns(man_cols, base, n)
    if params is None:
        return maneuver
    return with_leaves(params, par_cols), maneuver


def grid(*, base=None, params=None, **axes):
    """Cartesian product of the given axes as a batched :class:`~twqd_jax.Maneuver`.

    Args:
        base: values of the fields not varied (a Maneuver or dict); default the paper's
            reference case 20 m/s, −1.5 rad, 700/450 N m, 0.15 s ramp. Its
            ``anti_lock`` is kept (every scenario runs with or without ABS). A field of
            the base may be one :class:`~twqd_jax.Profile` (times and values (k,)): not
            varied, every scenario shares that history; varied, an axis value is the
            history's *level* — the base's shape scaled so that its knot value of largest
            magnitude (sign kept, :func:`profile_level`) equals the number, in the
            field's unit (``base`` peaking at 3000 N m and ``brake_torque_front=[1500.0,
            3000.0]`` give that history at half and full pressure; a base whose level is
            1 makes the number a plain multiplier). A base Profile that is 0 at every
            knot cannot be scaled (ValueError).
        params: pass a :class:`~twqd_jax.Params` to also vary parameter leaves named by
            path (``**{"road.mu_scale": [0.8, 1.0]}``); the result is then
            ``(batched params, batched maneuver)``.
        **axes: field name → 1-D values (units as in :class:`~twqd_jax.Maneuver`).
            The first axis varies slowest (like ``itertools.product``).

    Returns:
        Maneuver with every field of shape (N,), N = product of the axis lengths (a
        varied Profile field: values (N, k), times (k,); a shared one as given); or
        ``(Params, Maneuver)`` when ``params`` is given.

    Example:
        >>> m = grid(v0=[15.0, 20.0], brake_torque_front=[600.0, 700.0, 800.0])
        >>> m.v0.shape
        (6,)
    """
    if not axes:
        raise ValueError("grid needs at least one axis, e.g. grid(v0=[15.0, 20.0])")
    names = list(axes)
    values = []
    for k in names:
        v = np.atleast_1d(np.asarray(axes[k], dtype=float))
        if v.ndim != 1 or v.size == 0:
            raise ValueError(f"grid axis {k} must be a non-empty 1-D list of numbers")
        values.append(v)
    mesh = np.meshgrid(*values, indexing="ij")
    cols = {k: m.reshape(-1) for k, m in zip(names, mesh)}
    n = int(np.prod([v.size for v in values]))
    return _split_design(cols, params, base, n)


def random_design(
    bounds: dict, n: int, method: str = "uniform", seed: int = 0, *, base=None, params=None
):
    """Random design over box ``bounds`` with a fixed seed (NumPy ``default_rng``).

    Args:
        bounds: name → (low, high); names are Maneuver fields (or parameter paths with
            ``params=``, as in :func:`grid`).
        n: number of scenarios.
        method: ``"uniform"`` (independent uniform) or ``"lhs"`` (:func:`latin_hypercube`:
            each axis split into n equal strata, one point per stratum, strata shuffled
            independently per axis).
        seed: RNG seed; the same seed gives the same design.
        base, params: as in :func:`grid` (a bound of a field whose base is a Profile
            bounds the history's level).

    Returns:
        Maneuver with fields of shape (n,), or ``(Params, Maneuver)`` with ``params``.
    """
    if method not in ("uniform", "lhs"):
        raise ValueError(f"method must be 'uniform' or 'lhs', got {method!r}")
    n = int(n)
    if n < 1:
        raise ValueError(f"n must be a positive number of scenarios, got {n}")
    if not bounds:
        raise ValueError("bounds must name at least one axis, e.g. {'v0': (10.0, 30.0)}")
    edges = {}
    for k, b in bounds.items():
        lo, hi = (float(x) for x in b)
        if not (math.isfinite(lo) and math.isfinite(hi) and hi >= lo):
            raise ValueError(f"bounds[{k!r}] must be finite (low, high) with high ≥ low, got {b}")
        edges[k] = (lo, hi)
    rng = np.random.default_rng(seed)
    if method == "uniform":
        u = np.stack([rng.random(n) for _ in edges], axis=1)
    else:
        u = latin_hypercube(rng, n, len(edges))
    cols = {k: lo + (hi - lo) * u[:, j] for j, (k, (lo, hi)) in enumerate(edges.items())}
    return _split_design(cols, params, base, n)


def product(**axes) -> list[dict]:
    """All combinations of ``axes`` as a list of dicts (small helper for loops in scripts)."""
    names = list(axes)
    return [dict(zip(names, combo)) for combo in itertools.product(*(axes[k] for k in names))]
