"""The result of a sweep (:class:`SweepResult`): inputs, summaries, tables and CSV, and
its part files (:meth:`SweepResult.save` / :meth:`SweepResult.load`, docs/model.md §9.6).

For research: :meth:`SweepResult.to_pandas` (a DataFrame, one row per scenario),
:meth:`SweepResult.to_xarray` (a Dataset whose dimensions are the axes of a grid design,
or ``scenario`` for any other design) and :meth:`SweepResult.to_parquet`, read back by
:func:`read_sweep_parquet`; each carries the metadata of :meth:`SweepResult.metadata`
(twqd-jax version, step, horizon, design, parameters). pandas, xarray and pyarrow are the
optional extra ``twqd-jax[research]``, imported only by these methods.
"""

from __future__ import annotations

import dataclasses
import glob
import json
import math
import os
import re

import jax
import numpy as np

from ._pytree import field_names
from ._summary import FLAG_FIELDS, OUTPUT_UNITS, SUMMARY_FIELDS, ScenarioSummary, flat_summary
from ._units import KG_TO_MG

__all__ = ["SweepResult", "ScenarioSummary", "read_sweep_parquet"]

_KNOT_COLUMN = re.compile(r"^(\w+?)(\.times)?\[(\d+)\]$")


def knot_column(name: str):
    """``(field, is_time, j)`` for a column of a Profile's knot j (``"brake_torque_front[2]"``:
    its value; ``"brake_torque_front.times[2]"``: its time), else None."""
    m = _KNOT_COLUMN.match(name)
    return None if m is None else (m.group(1), m.group(2) is not None, int(m.group(3)))


PARQUET_METADATA_KEY = b"twqd"
"""Key of the JSON metadata (:meth:`SweepResult.metadata`) in a Parquet file's schema."""


def _require(module: str):
    """Import an optional research library, or a clear error naming the extra."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise ImportError(
            f"{module} is needed for this output; install the optional extra: "
            f"pip install 'twqd-jax[research]' (pandas, xarray, pyarrow)"
        ) from None


@dataclasses.dataclass(frozen=True)
class SweepResult:
    """Result of :func:`sweep` (host NumPy arrays, leading axis N = number of scenarios).

    Attributes:
        inputs: dict of the varied inputs, each (N,): every Maneuver field, and each batched
            parameter leaf by path (``"road.mu_scale"``), SI units. A field given as a
            :class:`~twqd_jax.Profile` is its level (the knot value of largest magnitude,
            sign kept) followed by its knots: ``name[j]`` the value at knot j (the field's
            unit) and ``name.times[j]`` its time [s]; a sweep with ABS has a column
            ``anti_lock`` (True in every row).
        summary: :class:`ScenarioSummary` of NumPy arrays (N, …); fields not requested by
            ``outputs`` are ``None``.
        series: batched :class:`~twqd_jax.Trajectory` (N, n_t, …) with ``full_series``,
            else ``None``.
        dt, duration: step and horizon used [s].
        seconds: wall-clock time of the sweep [s] (compilation included; of a merged
            result, the longest part's).
        n_devices: number of devices the batch was sharded over (1: not sharded; of a
            merged result, the sum over the parts).
        indices: ``None`` for a complete sweep; for one process's part of a distributed
            sweep (``sweep(..., distributed=True)``), the (N,) increasing positions of its
            rows in the whole design.
        n_total: number of scenarios of the whole design (``None``: N).
        process_index, process_count: the part's process and the number of parts.
        design_id: fingerprint of the whole design (inputs, dt, duration, float type);
            parts are merged only with parts of the same ``design_id``.
    """

    inputs: dict
    summary: ScenarioSummary
    series: object
    dt: float
    duration: float
    seconds: float
    n_devices: int = 1
    indices: object = None
    n_total: int | None = None
    process_index: int = 0
    process_count: int = 1
    design_id: str = ""

    def __len__(self) -> int:
        return int(self.summary.finite.shape[0])

    @property
    def anti_lock(self) -> bool:
        """Whether the scenarios ran with the anti-lock controller (a sweep's static
        switch: all or none)."""
        return "anti_lock" in self.inputs and bool(np.all(self.inputs["anti_lock"]))

    @property
    def valid(self) -> np.ndarray:
        """(N,) bool: finite and not spun (the runs the paper's trends are read on)."""
        return self.summary.finite & ~self.summary.spun

    def outputs(self) -> dict:
        """Flat scalar outputs (see :func:`flat_summary`), each (N,), SI (wear in kg)."""
        return {k: np.asarray(v) for k, v in flat_summary(self.summary, xp=np).items()}

    def table(self, *, mg: bool = True) -> dict:
        """Inputs, flat outputs (wear in mg when ``mg``) and the flags, column → (N,)."""
        cols = {k: np.asarray(v) for k, v in self.inputs.items()}
        for k, v in self.outputs().items():
            scale = KG_TO_MG if (mg and OUTPUT_UNITS[k] == "kg") else 1.0
            cols[_column_name(k, mg)] = v * scale
        for f in FLAG_FIELDS:
            x = getattr(self.summary, f)
            if x is not None:
                cols[f] = np.asarray(x).astype(int)
        return cols

    def to_csv(self, path, *, mg: bool = True, digits: int | None = None) -> None:
        """Write :meth:`table` as CSV (one row per scenario, header with units); numbers
        with ``digits`` significant digits (default: every digit, Python's ``repr``)."""
        cols = self.table(mg=mg)
        names = list(cols)
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(",".join(names) + "\n")
            for i in range(len(self)):
                fh.write(",".join(_fmt(cols[k][i], digits) for k in names) + "\n")

    # -----------------------------------------------------------------------------------
    # research formats
    # -----------------------------------------------------------------------------------
    def metadata(self, *, params=None, design=None) -> dict:
        """What a file of this result records beside the numbers (JSON-serialisable):
        ``twqd_version``, ``dt_s``, ``duration_s``, ``n_scenarios``, ``design_id``,
        ``seconds``, ``n_devices``, ``units`` (column → SI unit; wear in mg), ``design``
        (the caller's description, e.g. ``{"kind": "grid", "axes": [...]}``; default: the
        axes :meth:`grid_axes` finds) and ``params`` (the parameter file of ``params``,
        :func:`~twqd_jax._paramfile.dumps_params` JSON, when given)."""
        from . import __version__

        axes = self.grid_axes()
        if design is None:
            design = (
                {"kind": "grid", "axes": {k: v.tolist() for k, v in axes.items()}}
                if axes
                else {"kind": "scenarios", "varied": self.varied()}
            )
        meta = dict(
            twqd_version=__version__, dt_s=self.dt, duration_s=self.duration,
            n_scenarios=len(self), design_id=self.design_id, seconds=self.seconds,
            n_devices=self.n_devices, units=self.column_units(), design=design,
        )  # fmt: skip
        if params is not None:
            from ._paramfile import dumps_params

            meta["params"] = json.loads(dumps_params(params, "json"))
        return meta

    def column_units(self) -> dict:
        """Column of :meth:`table` (``mg=True``) → its unit (``""`` for flags)."""
        from ._maneuver import MANEUVER_TABLE
        from ._paramfile import PARAM_INFO
        from ._units import SI_UNIT

        units = {}
        for k in self.inputs:
            knot = knot_column(k)
            if k in MANEUVER_TABLE:
                units[k] = MANEUVER_TABLE[k].unit
            elif knot is not None and knot[0] in MANEUVER_TABLE:
                units[k] = "s" if knot[1] else MANEUVER_TABLE[knot[0]].unit
            elif "." in k and k.split(".")[0] in PARAM_INFO:
                g, leaf = k.split(".", 1)
                info = PARAM_INFO[g].get(leaf)
                units[k] = SI_UNIT[info.dimension] if info is not None else ""
            else:
                units[k] = ""
        for k in self.outputs():
            units[_column_name(k, True)] = "mg" if OUTPUT_UNITS[k] == "kg" else OUTPUT_UNITS[k]
        units.update({f: "" for f in FLAG_FIELDS if getattr(self.summary, f) is not None})
        return units

    def varied(self) -> list:
        """Names of the inputs that take more than one value, in input order."""
        return [k for k, v in self.inputs.items() if np.unique(np.asarray(v)).size > 1]

    def grid_axes(self) -> dict:
        """The axes of a Cartesian grid design, slowest first (as :func:`~twqd_jax.grid`
        orders them), name → values; ``{}`` when the rows are not a complete grid in that
        order (a random design, a part, a filtered result). A Profile's knot columns are
        never axes (its level column is the one a design varies); where they vary they
        are per-cell coordinates of :meth:`to_xarray`."""
        names = [k for k in self.varied() if knot_column(k) is None]
        if not names:
            return {}
        cols = {k: np.asarray(self.inputs[k]) for k in names}
        changes = {k: int(np.sum(v[1:] != v[:-1])) for k, v in cols.items()}
        names.sort(key=lambda k: changes[k])  # the slowest axis changes least often
        values = {k: cols[k][np.sort(np.unique(cols[k], return_index=True)[1])] for k in names}
        if int(np.prod([v.size for v in values.values()])) != len(self):
            return {}
        mesh = np.meshgrid(*values.values(), indexing="ij")
        if all(np.array_equal(m.reshape(-1), cols[k]) for k, m in zip(names, mesh)):
            return values
        return {}

    def to_pandas(self, *, params=None, design=None):
        """:meth:`table` (SI, wear in mg) as a ``pandas.DataFrame``, one row per scenario;
        ``df.attrs`` holds :meth:`metadata`. Needs the ``research`` extra."""
        pd = _require("pandas")
        df = pd.DataFrame({k: np.asarray(v) for k, v in self.table(mg=True).items()})
        for f in FLAG_FIELDS:
            if f in df:
                df[f] = df[f].astype(bool)
        df.attrs.update(self.metadata(params=params, design=design))
        return df

    def to_xarray(self, *, params=None, design=None):
        """The result as an ``xarray.Dataset``: each output and flag a data variable (SI,
        wear in mg, ``units`` attribute). A grid design (:meth:`grid_axes`) has one
        dimension per axis, with the axis values as coordinates; any other design one
        dimension ``scenario`` with the inputs as coordinates along it. Inputs that do not
        vary are scalar coordinates. ``ds.attrs`` holds :meth:`metadata` (nested values
        as JSON text, since netCDF attributes are flat). Needs the ``research`` extra."""
        xr = _require("xarray")
        table = self.table(mg=True)
        units = self.column_units()
        axes = self.grid_axes()
        varied = set(self.varied())
        if axes:
            dims, shape = tuple(axes), tuple(v.size for v in axes.values())
            coords = {k: (k, v, {"units": units[k]}) for k, v in axes.items()}
            # varied inputs that are not axes (a Profile's knots): one value per cell
            coords.update({k: (dims, np.asarray(table[k]).reshape(shape), {"units": units[k]})
                           for k in self.inputs if k in varied and k not in axes})  # fmt: skip
        else:
            dims, shape = ("scenario",), (len(self),)
            coords = {"scenario": np.arange(len(self))}
            coords.update({k: ("scenario", np.asarray(table[k]), {"units": units[k]})
                           for k in self.inputs if k in varied})  # fmt: skip
        for k in self.inputs:
            if k not in varied:
                coords[k] = ((), np.asarray(table[k])[0], {"units": units[k]})
        data = {}
        for k, v in table.items():
            if k in self.inputs:
                continue
            v = np.asarray(v).reshape(shape)
            if k in FLAG_FIELDS:
                v = v.astype(bool)
            data[k] = (dims, v, {"units": units[k]})
        meta = self.metadata(params=params, design=design)
        attrs = {k: (json.dumps(v) if isinstance(v, (dict, list)) else v) for k, v in meta.items()}
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def to_parquet(self, path, *, params=None, design=None) -> str:
        """Write :meth:`to_pandas` as a Parquet file (pyarrow), :meth:`metadata` as JSON
        under the schema key ``twqd``; :func:`read_sweep_parquet` reads both back. Returns
        the path. Needs the ``research`` extra."""
        _require("pandas")
        pa = _require("pyarrow")
        pq = _require("pyarrow.parquet")
        df = self.to_pandas(params=params, design=design)
        meta = dict(df.attrs)
        df.attrs.clear()  # kept under our own key, not pandas' copy of it
        table = pa.Table.from_pandas(df, preserve_index=False)
        schema_meta = dict(table.schema.metadata or {})
        schema_meta[PARQUET_METADATA_KEY] = json.dumps(meta).encode("utf-8")
        pq.write_table(table.replace_schema_metadata(schema_meta), os.fspath(path))
        return os.fspath(path)

    def describe(self) -> dict:
        """Min / mean / max of each flat output over the finite scenarios (non-finite
        scenarios are left out of every reduction), plus the counts."""
        ok = self.summary.finite
        out = {
            "n": len(self),
            "n_nonfinite": int(np.sum(~ok)),
            "n_spun": int(np.sum(np.asarray(self.summary.spun))),
        }
        for k, v in self.outputs().items():
            good = v[ok]
            out[k] = (
                dict(min=float(good.min()), mean=float(good.mean()), max=float(good.max()))
                if good.size
                else dict(min=math.nan, mean=math.nan, max=math.nan)
            )
        return out

    # -----------------------------------------------------------------------------------
    # part files
    # -----------------------------------------------------------------------------------
    @property
    def is_part(self) -> bool:
        """True for one process's part of a distributed sweep (``indices`` is set)."""
        return self.indices is not None

    def save(self, path) -> str:
        """Write this result (a part or a complete sweep) as one ``.npz`` part file in the
        folder ``path`` (created if missing): ``part-IIIII-of-PPPPP.npz`` for process I of
        P (a complete sweep: ``part-00000-of-00001.npz``), holding the inputs, the
        requested summary fields, the series if any, the rows' positions in the design and
        the metadata (dt [s], duration [s], design fingerprint). Written atomically
        (a temporary file renamed), so a reader never sees half a part. Returns the file.
        """
        os.makedirs(path, exist_ok=True)
        n = len(self)
        idx = np.arange(n) if self.indices is None else np.asarray(self.indices)
        arrays = {"indices": idx.astype(np.int64)}
        for k, v in self.inputs.items():
            arrays[f"inputs/{k}"] = np.asarray(v)
        fields = [f for f in SUMMARY_FIELDS if getattr(self.summary, f) is not None]
        for f in fields:
            arrays[f"summary/{f}"] = np.asarray(getattr(self.summary, f))
        series_keys = []
        if self.series is not None:
            for key, leaf in _series_leaves(self.series):
                series_keys.append(key)
                arrays[f"series/{key}"] = np.asarray(leaf)
        meta = {
            "format": PART_FORMAT, "dt": self.dt, "duration": self.duration,
            "seconds": self.seconds, "n_devices": self.n_devices, "n_total": self.total,
            "process_index": self.process_index, "process_count": self.process_count,
            "design_id": self.design_id, "inputs": list(self.inputs), "summary": fields,
            "series": series_keys,
        }  # fmt: skip
        arrays["meta"] = np.asarray(json.dumps(meta))
        name = os.path.join(path, part_name(self.process_index, self.process_count))
        tmp = f"{name}.{os.getpid()}.tmp"
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
        os.replace(tmp, name)
        return name

    @property
    def total(self) -> int:
        """Scenarios of the whole design (``n_total``, or N for a complete result)."""
        return len(self) if self.n_total is None else int(self.n_total)

    @classmethod
    def load(cls, path, *, design_id: str | None = None) -> SweepResult:
        """Read the part files in the folder ``path`` (:meth:`save`) and merge them in
        input order (:meth:`merge`).

        Args:
            path: folder of ``part-*-of-*.npz`` files.
            design_id: keep only the parts of this design (default: the folder must hold
                the parts of exactly one sweep).

        Raises:
            FileNotFoundError: no part file in ``path``.
            ValueError: parts of several sweeps (and no ``design_id``), or an incomplete
                or inconsistent set (the message names what is missing).
        """
        files = sorted(glob.glob(os.path.join(path, "part-*-of-*.npz")))
        if not files:
            raise FileNotFoundError(f"SweepResult.load: no part-*-of-*.npz file in {path}")
        parts = [read_part(f) for f in files]
        if design_id is not None:
            parts = [p for p in parts if p.design_id == design_id]
            if not parts:
                raise ValueError(f"SweepResult.load: no part of design {design_id} in {path}")
        groups = sorted({(p.design_id, p.process_count) for p in parts})
        if len(groups) > 1:
            raise ValueError(
                f"SweepResult.load: {path} holds parts of {len(groups)} sweeps "
                f"(design_id, process_count) {groups}; pass design_id= or clean the folder"
            )
        return cls.merge(parts)

    @classmethod
    def merge(cls, parts) -> SweepResult:
        """One result from the parts of a sweep, rows in input order.

        Every part must come from the same design (``design_id``) with the same
        ``process_count``, the same requested outputs and (absent or present) series,
        and together the parts must cover every scenario exactly once.

        Raises:
            ValueError: no parts, parts of different designs, missing or repeated rows.
        """
        parts = list(parts)
        if not parts:
            raise ValueError("SweepResult.merge: parts must hold at least one result")
        first = parts[0]
        if len(parts) == 1 and first.indices is None:
            return first
        ids = {p.design_id for p in parts}
        counts = {p.process_count for p in parts}
        totals = {p.total for p in parts}
        if len(ids) > 1 or len(counts) > 1 or len(totals) > 1:
            raise ValueError(
                "SweepResult.merge: the parts come from different sweeps (design_id "
                f"{sorted(ids)}, process_count {sorted(counts)}, n_total {sorted(totals)})"
            )
        n = totals.pop()
        have = sorted(p.process_index for p in parts)
        want = list(range(first.process_count))
        if have != want:
            missing = sorted(set(want) - set(have))
            raise ValueError(
                f"SweepResult.merge: parts of processes {have} given; need each of 0 … "
                f"{first.process_count - 1} exactly once (missing {missing})"
            )
        where = np.concatenate(
            [np.arange(len(p)) if p.indices is None else np.asarray(p.indices) for p in parts]
        )
        if where.size != n or not np.array_equal(np.sort(where), np.arange(n)):
            raise ValueError(
                f"SweepResult.merge: the parts hold {where.size} rows for {n} scenarios; "
                "every scenario must appear exactly once"
            )

        def cat(*xs):
            if any(x is None for x in xs):
                if not all(x is None for x in xs):
                    raise ValueError("SweepResult.merge: the parts requested different outputs")
                return None
            r = np.concatenate([np.asarray(x) for x in xs])
            out = np.empty((n,) + r.shape[1:], r.dtype)
            out[where] = r
            return out

        keys = [tuple(p.inputs) for p in parts]
        if len(set(keys)) > 1:
            raise ValueError("SweepResult.merge: the parts have different input columns")
        inputs = {k: cat(*[p.inputs[k] for p in parts]) for k in first.inputs}
        summary = ScenarioSummary(
            **{f: cat(*[getattr(p.summary, f) for p in parts]) for f in SUMMARY_FIELDS}
        )
        if any(p.series is None for p in parts):
            if not all(p.series is None for p in parts):
                raise ValueError("SweepResult.merge: only some parts hold series")
            series = None
        else:
            series = jax.tree_util.tree_map(cat, *[p.series for p in parts])
        return cls(
            inputs=inputs, summary=summary, series=series, dt=first.dt,
            duration=first.duration, seconds=max(p.seconds for p in parts),
            n_devices=sum(p.n_devices for p in parts), indices=None, n_total=n,
            process_index=0, process_count=1, design_id=first.design_id,
        )  # fmt: skip


PART_FORMAT = 1  # version of the part-file layout


def part_name(process_index: int, process_count: int) -> str:
    """File name of a part: ``part-IIIII-of-PPPPP.npz``."""
    return f"part-{int(process_index):05d}-of-{int(process_count):05d}.npz"


def _series_template(anti_lock: bool = False):
    from ._simulate import Trajectory
    from ._vehicle import VehicleState

    # without ABS the state has no anti-lock leaf (abs_release None); with it, one
    vs = VehicleState(**{f: (None if f == "abs_release" and not anti_lock else 0)
                         for f in field_names(VehicleState)})  # fmt: skip
    return Trajectory(**{f: (vs if f == "final" else 0) for f in field_names(Trajectory)})


def _series_leaves(series):
    return [
        (jax.tree_util.keystr(k), x) for k, x in jax.tree_util.tree_flatten_with_path(series)[0]
    ]


def read_meta(file) -> dict:
    """The metadata of a part file (dt [s], duration [s], design_id, process index and
    count, …) without reading its arrays."""
    with np.load(file, allow_pickle=False) as z:
        return json.loads(str(z["meta"]))


def read_part(file) -> SweepResult:
    """One part file written by :meth:`SweepResult.save`, as a :class:`SweepResult`."""
    with np.load(file, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        if meta.get("format") != PART_FORMAT:
            raise ValueError(
                f"{file}: part format {meta.get('format')!r}; this version reads {PART_FORMAT}"
            )
        inputs = {k: z[f"inputs/{k}"] for k in meta["inputs"]}
        summary = ScenarioSummary(
            **{f: (z[f"summary/{f}"] if f in meta["summary"] else None) for f in SUMMARY_FIELDS}
        )
        series = None
        if meta["series"]:
            template = _series_template(any("abs_release" in k for k in meta["series"]))
            keys = [k for k, _ in _series_leaves(template)]
            if keys != meta["series"]:
                raise ValueError(f"{file}: its series fields differ from this version's")
            series = jax.tree_util.tree_unflatten(
                jax.tree_util.tree_structure(template), [z[f"series/{k}"] for k in keys]
            )
        indices = z["indices"]
    complete = meta["process_count"] == 1
    return SweepResult(
        inputs=inputs, summary=summary, series=series, dt=meta["dt"],
        duration=meta["duration"], seconds=meta["seconds"], n_devices=meta["n_devices"],
        indices=None if complete else indices, n_total=meta["n_total"],
        process_index=meta["process_index"], process_count=meta["process_count"],
        design_id=meta["design_id"],
    )  # fmt: skip


def _column_name(k, mg):
    unit = OUTPUT_UNITS[k]
    if unit == "kg" and mg:
        unit = "mg"
    return f"{k}_{unit.replace('/', '_per_')}"


def _fmt(x, digits=None) -> str:
    if isinstance(x, (np.integer, int, np.bool_, bool)):
        return str(int(x))
    if digits is not None and math.isfinite(float(x)):
        return repr(float(f"{float(x):.{digits}g}"))
    return repr(float(x))


def read_sweep_parquet(path):
    """Read a file of :meth:`SweepResult.to_parquet`: a ``pandas.DataFrame`` (one row
    per scenario, SI, wear in mg) whose ``attrs`` are the file's metadata
    (:meth:`SweepResult.metadata`). Needs the ``research`` extra."""
    _require("pandas")
    pq = _require("pyarrow.parquet")
    table = pq.read_table(os.fspath(path))
    raw = (table.schema.metadata or {}).get(PARQUET_METADATA_KEY)
    df = table.to_pandas()
    df.attrs.clear()
    if raw is not None:
        df.attrs.update(json.loads(raw.decode("utf-8")))
    return df
