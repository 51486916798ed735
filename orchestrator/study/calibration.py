"""Model updating: fit scenario parameters to measured peaks and rms values.

``mdof calibrate`` (:mod:`orchestrator.cli.calibrate`) is :func:`calibrate`: bounded least
squares (:func:`scipy.optimize.least_squares`, trust region reflective) over the weighted
relative errors of measured quantities (:func:`read_targets`), each evaluation a run of the
scenario through the master. The finite-difference Jacobian's runs of one iterate go out as one
batch (:class:`orchestrator.sweep.batch.Batch`: Dask workers, or this process). At the optimum
the Jacobian gives the sensitivities (elasticities), the parameters' covariance, confidence
intervals and correlations, and from them the identifiability verdict of every parameter
(:data:`RULES`). Method and formulas: ``docs/calibration.md``.
"""

from __future__ import annotations

import csv
import datetime as _dt
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from orchestrator.cosim import interrupt
from orchestrator.cosim import scenario as sc
from orchestrator.errors import Interrupted, MdofError
from orchestrator.files import json_text, read_text, write_text

#: the metrics a target can name
METRICS = ("peak", "rms")
#: the columns of a targets file (weight optional)
COLUMNS = ("variable", "metric", "value", "weight")
#: the shipped target files
TARGETS = Path(__file__).resolve().parent / "targets"
#: a parameter is poorly identified when no target's elasticity reaches this (|d ln y / d ln p|)
ELASTICITY_MIN = 0.01
#: ... or when it correlates with another fitted parameter beyond this (|r|)
CORRELATION_MAX = 0.9
#: confidence level of the intervals
CONFIDENCE = 0.95
#: forward-difference step in the optimizer's coordinate (ln p, or p over its range)
FD_STEP = 1e-3
#: the optimizer's stopping tolerances (scipy.optimize.least_squares: relative step of the
#: coordinates, relative change of the cost, scaled gradient)
XTOL, FTOL, GTOL = 1e-5, 1e-8, 1e-8
#: the identifiability rules, as written into calibration.json
RULES = {
    "insensitive": f"no target's elasticity |d ln y / d ln p| reaches {ELASTICITY_MIN}",
    "at_bound": "the optimum is on a bound: the value is a limit, not an estimate",
    "ci_wider_than_bounds": "the confidence interval is wider than the bounds HI - LO",
    "ci_wider_than_value": "the confidence interval is wider than the value itself",
    "correlated": f"|correlation| > {CORRELATION_MAX} with another fitted parameter",
    "no_dof": "no more weighted targets than parameters: no residual variance, no interval",
    "rank_deficient": "the Jacobian's columns are linearly dependent at the optimum",
}
_NOT_FITTABLE = {"experiment", "delay", "guard", "record"}
_REAL_TYPES = {"Real", "Float64", "Float32"}


# -- inputs -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Target:
    """One measured quantity: the ``metric`` of ``variable`` is ``value`` (SI)."""

    variable: str
    metric: str
    value: float
    weight: float = 1.0

    @property
    def key(self) -> str:
        """``variable:metric``, the target's name in calibration.json."""
        return f"{self.variable}:{self.metric}"


@dataclass
class FitParam:
    """A fitted parameter: its ``--set`` name, bounds and start (None: the scenario's value).

    ``key`` may name several ``--set`` keys separated by commas outside brackets
    (``frame.K[1,2],frame.K[2,1]``): one fitted value given to all of them.
    """

    key: str
    lo: float
    hi: float
    start: float | None = None

    @property
    def keys(self) -> list[str]:
        """The ``--set`` keys the value goes to."""
        return split_keys(self.key)

    @property
    def log(self) -> bool:
        """Fitted in ln p (positive bounds), else in p over its range."""
        return self.lo > 0

    @property
    def scale(self) -> float:
        """The unit of the optimizer's coordinate of a linear parameter."""
        return self.hi - self.lo

    def to_z(self, p: float) -> float:
        """The optimizer's coordinate of value ``p``."""
        return math.log(p) if self.log else p / self.scale

    def to_p(self, z: float) -> float:
        """The value at optimizer coordinate ``z``."""
        return math.exp(z) if self.log else z * self.scale

    def dp_dz(self, p: float) -> float:
        """d p / d z at value ``p``."""
        return p if self.log else self.scale


def _float(text: str, what: str) -> float:
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise MdofError(f"{what}: expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise MdofError(f"{what}: expected a finite number, got {text!r}")
    return v


def split_keys(text: str) -> list[str]:
    """The ``--set`` keys of a ``--fit``: split at the commas outside brackets, so that
    ``frame.K[1,1]`` is one key and ``frame.K[1,2],frame.K[2,1]`` two. ValueError for an empty
    key or unbalanced brackets."""
    keys, depth, cur = [], 0, ""
    for ch in text:
        depth += (ch == "[") - (ch == "]")
        if depth < 0:
            raise ValueError("a ']' without its '['")
        if ch == "," and depth == 0:
            keys.append(cur.strip())
            cur = ""
        else:
            cur += ch
    keys.append(cur.strip())
    if depth:
        raise ValueError("a '[' without its ']'")
    if not all(keys):
        raise ValueError("an empty key (two commas, or one at an end)")
    return keys


def parse_fit(text: str) -> FitParam:
    """``KEYS=LO:HI`` or ``KEYS=LO:HI:START`` (a ``--fit`` argument; grammar in
    docs/calibration.md)."""
    if not isinstance(text, str):
        raise MdofError(f"--fit {text!r}: expected a PARAM=LO:HI string")
    key, eq, rng = text.partition("=")
    key = key.strip()
    parts = rng.split(":")
    if not eq or not key or len(parts) not in (2, 3):
        raise MdofError(f"--fit {text!r}: expected PARAM=LO:HI or PARAM=LO:HI:START")
    try:
        split_keys(key)
    except ValueError as exc:
        raise MdofError(f"--fit {text!r}: {exc} in {key!r}") from None
    lo = _float(parts[0], f"--fit {key}: LO")
    hi = _float(parts[1], f"--fit {key}: HI")
    if lo >= hi:
        raise MdofError(f"--fit {key}={rng}: LO must be < HI")
    start = _float(parts[2], f"--fit {key}: START") if len(parts) == 3 else None
    if start is not None and not lo <= start <= hi:
        raise MdofError(f"--fit {key}={rng}: START {start:g} is outside [{lo:g}, {hi:g}]")
    return FitParam(key, lo, hi, start)


def read_targets(path: str | Path) -> list[Target]:
    """A targets CSV: header ``variable,metric,value,weight``, one measured quantity a row.

    UTF-8 (a byte-order mark, as spreadsheets write it, is skipped); lines starting with ``#``
    are comments; ``weight`` is optional (default 1, >= 0); every row has the header's number
    of fields. Values are SI and > 0: a peak (max |y|) and an rms are magnitudes, and the
    errors are relative.
    """
    text = read_text(path, "--targets")
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise MdofError(f"--targets {path}: empty (no header, no targets)")
    header, *rows = list(csv.reader(lines))
    cols = [c.strip() for c in header]
    missing = [c for c in ("variable", "metric", "value") if c not in cols]
    if missing:
        raise MdofError(f"--targets {path}: header {','.join(cols)!r} lacks {', '.join(missing)}; "
                        "expected variable,metric,value,weight")
    extra = [c for c in cols if c not in COLUMNS] + [c for c in COLUMNS if cols.count(c) > 1]
    if extra:
        raise MdofError(f"--targets {path}: header column {extra[0]!r} is unknown or given twice; "
                        f"expected {','.join(COLUMNS)}")
    out: list[Target] = []
    seen: set[str] = set()
    for n, fields in enumerate(rows, start=1):
        where = f"--targets {path}: row {n}"
        if len(fields) != len(cols):
            raise MdofError(f"{where}: {len(fields)} fields, the header has {len(cols)} "
                            f"({','.join(cols)})")
        row = dict(zip(cols, (f.strip() for f in fields), strict=True))
        metric = row["metric"]
        if metric not in METRICS:
            raise MdofError(f"{where}: metric {metric!r}: expected one of {', '.join(METRICS)}")
        value = _float(row["value"], f"{where}: value")
        if value <= 0:
            raise MdofError(f"{where}: value {value:g}: a {metric} is a magnitude and the errors "
                            "are relative, so a target must be > 0")
        weight = _float(row.get("weight") or "1", f"{where}: weight")
        if weight < 0:
            raise MdofError(f"{where}: weight {weight:g} must be >= 0")
        t = Target(row["variable"], metric, value, weight)
        if not t.variable:
            raise MdofError(f"{where}: no variable")
        if t.key in seen:
            raise MdofError(f"{where}: {t.key} given twice")
        seen.add(t.key)
        out.append(t)
    if not out:
        raise MdofError(f"--targets {path}: no targets (only a header)")
    if not any(t.weight > 0 for t in out):
        raise MdofError(f"--targets {path}: every weight is 0")
    return out


def _overrides(sets: Sequence[str], fits: Sequence[FitParam], p: Sequence[float]) -> list[str]:
    return [*sets, *(f"{k}={float(v)!r}" for f, v in zip(fits, p, strict=True) for k in f.keys)]


def _probe_sets(s: sc.Scenario) -> list[str]:
    """Overrides that shorten a run to a few steps (the checks before the fit)."""
    h = s.output_interval or s.step
    return [f"experiment.stop={s.start + 2 * h!r}"]


def check_inputs(scenario: str | dict[str, Any], sets: Sequence[str], fits: Sequence[FitParam],
                 targets: Sequence[Target]) -> tuple[dict[str, float], dict[str, list[str]]]:
    """Refuse what cannot be fitted, before any long run.

    Each fitted key must be a real-valued parameter of a component (``COMP.PARAM``) or a
    parameter set (``SET.PARAM``); the scenario must run for a few steps at each parameter's LO
    and at its HI (the models' own range checks); every target must name a recorded variable.

    Returns
    -------
    starts : dict
        The start of every parameter, by its ``--fit`` key.
    reach : dict
        The components each fitted key's head (``COMP`` or ``SET``) reaches.
    """
    from orchestrator.cosim.master import run
    from orchestrator.cosim.resolve import check_parameter_names, resolve_fmu
    from orchestrator.host.archive import load as load_archive

    if not fits:
        raise MdofError("calibrate: nothing to fit: give at least one --fit PARAM=LO:HI")
    keys = [k for f in fits for k in f.keys]
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        raise MdofError(f"--fit {dup[0]}: given twice")
    s = sc.load(scenario, list(sets))
    check_parameter_names(s)  # a --set naming no parameter: said so, not blamed on a bound
    starts: dict[str, float] = {}
    reach: dict[str, list[str]] = {}
    for f, key in [(g, k) for g in fits for k in g.keys]:
        head, _, param = key.partition(".")
        if not param or head in _NOT_FITTABLE or param in ("fmu", "step_multiple"):
            raise MdofError(f"--fit {key}: not a fittable parameter: give COMPONENT.PARAMETER "
                            "or SET.PARAMETER (a real-valued parameter)")
        if head in s.components:
            comps = [head]
        elif head in s.source.get("parameter_sets", {}):
            comps = list(s.source["parameter_sets"][head]["apply_to"])  # never empty (load)
        else:
            raise MdofError(f"--fit {key}: unknown component or parameter set {head!r}; "
                            f"components: {', '.join(s.components)}")
        reach[head] = comps
        start = starts.get(f.key, f.start)
        for cname in comps:
            md = load_archive(resolve_fmu(s.components[cname].fmu, s.base_dir)).md
            var = next((v for v in md.modelVariables if v.name == param), None)
            if var is None:
                raise MdofError(f"--fit {key}: {cname} ({s.components[cname].fmu}) has no "
                                f"parameter {param!r}")
            if var.causality != "parameter" or var.type not in _REAL_TYPES:
                raise MdofError(f"--fit {key}: {cname}.{param} is a {var.type} "
                                f"{var.causality}, not a settable real-valued parameter")
            if start is None:
                v = s.components[cname].parameters.get(param, var.start)
                start = _float(str(v), f"--fit {key}: the scenario's value")
        assert start is not None
        starts.setdefault(f.key, min(max(start, f.lo), f.hi))
    others = [starts[g.key] for g in fits]
    names: list[str] = []
    for i, f in enumerate(fits):
        for bound in (f.lo, f.hi):
            p = list(others)
            p[i] = bound
            try:
                res = run(scenario, [*_overrides(sets, fits, p), *_probe_sets(s)])
            except MdofError as exc:
                raise MdofError(f"--fit {f.key}={f.lo:g}:{f.hi:g}: the model refuses "
                                f"{f.key}={bound:g}: {exc}") from None
            if not res.ok:
                raise MdofError(f"--fit {f.key}={f.lo:g}:{f.hi:g}: the run at {f.key}={bound:g} "
                                f"fails: {res.message}")
            names = res.names
    for t in targets:
        if t.variable not in names:
            shown = ", ".join(names[:12]) + (", ..." if len(names) > 12 else "")
            raise MdofError(f"--targets: unknown variable {t.variable!r} (recorded: {shown})")
    return starts, reach


# -- the fit ----------------------------------------------------------------------------------
@dataclass
class _Problem:
    """The residual function and its Jacobian over batches of runs, with a cache by point."""

    batch: Any
    scenario: str | dict[str, Any]
    sets: list[str]
    fits: list[FitParam]
    targets: list[Target]
    progress: bool = True
    cache: dict[bytes, np.ndarray] = field(default_factory=dict)
    history: list[dict[str, Any]] = field(default_factory=list)
    t0: float = field(default_factory=time.perf_counter)

    def __post_init__(self) -> None:
        self.value = np.array([t.value for t in self.targets])
        self.sqrt_w = np.sqrt([t.weight for t in self.targets])

    def params(self, z: np.ndarray) -> list[float]:
        return [f.to_p(float(v)) for f, v in zip(self.fits, z, strict=True)]

    def outputs(self, zs: list[np.ndarray]) -> list[np.ndarray]:
        """The targets' model values at each point (runs only the points not cached)."""
        todo = list({z.tobytes(): z for z in zs if z.tobytes() not in self.cache}.values())
        if todo:
            rows = self.batch.run([(self.scenario, _overrides(self.sets, self.fits, self.params(z)))
                                   for z in todo])
            for z, row in zip(todo, rows, strict=True):
                if row.get("status") == "interrupted":
                    interrupt.check()  # SIGINT / SIGTERM: exit 130 / 143, not a failed run
                if row.get("status") != "ok":
                    pv = ", ".join(f"{f.key}={v:.6g}" for f, v in zip(self.fits, self.params(z),
                                                                       strict=True))
                    raise MdofError(f"calibrate: the run at {pv} {row.get('status')}: "
                                    f"{row.get('error')}")
                self.cache[z.tobytes()] = np.array([row[f"{t.metric}:{t.variable}"]
                                                    for t in self.targets])
        return [self.cache[z.tobytes()] for z in zs]

    def residuals_of(self, y: np.ndarray) -> np.ndarray:
        """sqrt(w_i) (y_i - t_i) / |t_i|."""
        return self.sqrt_w * (y - self.value) / np.abs(self.value)

    def fun(self, z: np.ndarray) -> np.ndarray:
        r = self.residuals_of(self.outputs([np.asarray(z, float)])[0])
        self._log(z, r)
        return r

    def derivatives(self, z: np.ndarray, zlo: np.ndarray, zhi: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
        """(y, dy/dz) at z by forward differences (backward next to an upper bound)."""
        z = np.asarray(z, float)
        steps = np.where(z + FD_STEP <= zhi, FD_STEP, -np.minimum(FD_STEP, (z - zlo) / 2))
        pts = [z]
        for j in range(len(z)):
            zj = z.copy()
            zj[j] += steps[j]
            pts.append(zj)
        ys = self.outputs(pts)
        dy = np.column_stack([(ys[j + 1] - ys[0]) / steps[j] for j in range(len(z))])
        return ys[0], dy

    def _log(self, z: np.ndarray, r: np.ndarray) -> None:
        cost = 0.5 * float(r @ r)
        p = self.params(np.asarray(z, float))
        self.history.append({"evaluation": len(self.history) + 1, "runs": self.batch.runs,
                             "cost": cost, "wall_time_s": time.perf_counter() - self.t0,
                             "parameters": dict(zip([f.key for f in self.fits], p, strict=True))})
        if self.progress:
            pv = "  ".join(f"{f.key}={v:.5g}" for f, v in zip(self.fits, p, strict=True))
            print(f"calibrate: eval {len(self.history):>3}  runs {self.batch.runs:>4}  "
                  f"{time.perf_counter() - self.t0:7.1f} s  cost {cost:.6e}  {pv}",
                  file=sys.stderr, flush=True)


@dataclass
class Calibration:
    """What :func:`calibrate` found; :meth:`to_json` is calibration.json."""

    data: dict[str, Any]

    @property
    def fitted(self) -> dict[str, float]:
        """The fitted values keyed by their ``--set`` names."""
        return self.data["fitted"]

    @property
    def identified(self) -> dict[str, bool]:
        """Per parameter: True when no identifiability rule flags it."""
        return {k: v["identified"] for k, v in self.data["parameters"].items()}

    def to_json(self) -> str:
        """calibration.json's text (strict JSON: a non-finite value is null, with a note)."""
        return json_text(self.data, indent=2)

    def summary(self) -> str:
        """The printed summary: parameters with intervals or their poor-identification reasons,
        then every target before and after."""
        d = self.data
        lines = [f"calibration of {d['scenario']} against {len(d['targets'])} targets: "
                 f"{d['runs']} runs in {d['wall_time_s']:.1f} s on {d['workers']} worker(s); "
                 f"cost {d['cost_before']:.4g} -> {d['cost_after']:.4g} ({d['optimizer']['message']})"]
        for k, v in d["parameters"].items():
            if v["identified"]:
                lo, hi = v["ci95"]
                lines.append(f"  {k} = {v['value']:.5g}  (95 % CI {lo:.5g} .. {hi:.5g}; "
                             f"start {v['start']:.5g}; well identified)")
            else:
                ci = v["ci95"]
                ci_txt = f"95 % CI {ci[0]:.3g} .. {ci[1]:.3g}" if ci else "no interval"
                lines.append(f"  {k} ~ {v['value']:.4g}  POORLY IDENTIFIED ({'; '.join(v['reasons'])}; "
                             f"{ci_txt}); start {v['start']:.5g}")
        lines.append("  target                     measured      before (err %)      after (err %)")
        for t in d["targets"]:
            lines.append(f"  {t['target']:<24} {t['value']:>10.5g}  {t['model_before']:>10.5g} "
                         f"({100 * t['error_before']:+6.1f})  {t['model_after']:>10.5g} "
                         f"({100 * t['error_after']:+6.1f})")
        return "\n".join(lines)


def _t_quantile(dof: int) -> float:
    from scipy import stats

    return float(stats.t.ppf(0.5 + CONFIDENCE / 2, dof))


def statistics(fits: Sequence[FitParam], p: np.ndarray, y: np.ndarray, dy_dz: np.ndarray,
               r: np.ndarray, sqrt_w: np.ndarray, values: np.ndarray, dof: int
               ) -> dict[str, Any]:
    """Elasticities, covariance, intervals, correlations and verdicts at the optimum.

    Parameters
    ----------
    fits, p : the parameters and their fitted values.
    y, dy_dz : model values of the targets and their derivatives in the optimizer coordinates.
    r : the weighted relative residuals; ``sqrt_w``, ``values``: the targets' sqrt(weight), value.
    dof : weighted targets minus parameters.
    """
    n = len(fits)
    dpdz = np.array([f.dp_dz(float(v)) for f, v in zip(fits, p, strict=True)])
    dy_dp = dy_dz / dpdz
    elast = dy_dp * p[None, :] / y[:, None]
    jr = (sqrt_w / np.abs(values))[:, None] * dy_dz  # d r / d z
    jtj = jr.T @ jr
    rank = int(np.linalg.matrix_rank(jtj)) if n else 0
    s2 = float(r @ r) / dof if dof > 0 else math.nan
    cov_z = s2 * np.linalg.pinv(jtj) if dof > 0 else np.full((n, n), math.nan)
    cov_p = cov_z * np.outer(dpdz, dpdz)
    sd_z = np.sqrt(np.clip(np.diag(cov_z), 0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_z / np.outer(sd_z, sd_z)
    sd = np.sqrt(np.clip(np.diag(cov_p), 0, None))
    t = _t_quantile(dof) if dof > 0 else math.nan
    weighted = sqrt_w > 0
    params: dict[str, Any] = {}
    for j, f in enumerate(fits):
        reasons, flags = [], []
        e_max = float(np.max(np.abs(elast[weighted, j]))) if weighted.any() else 0.0
        if e_max < ELASTICITY_MIN:
            flags.append("insensitive")
            reasons.append(f"largest elasticity {e_max:.2g} < {ELASTICITY_MIN}")
        span = f.to_z(f.hi) - f.to_z(f.lo)
        zj = f.to_z(float(p[j]))
        if min(zj - f.to_z(f.lo), f.to_z(f.hi) - zj) <= 1e-4 * span:
            flags.append("at_bound")
            reasons.append(f"at its bound {f.lo if zj - f.to_z(f.lo) < span / 2 else f.hi:g}")
        if rank < n:
            flags.append("rank_deficient")
            reasons.append(f"Jacobian rank {rank} < {n}")
        ci = None
        if dof <= 0:
            flags.append("no_dof")
            reasons.append(f"{dof + n} weighted targets for {n} parameters")
        else:
            ci = [float(p[j] - t * sd[j]), float(p[j] + t * sd[j])]
            width = ci[1] - ci[0]
            if width > f.hi - f.lo:
                flags.append("ci_wider_than_bounds")
                reasons.append(f"CI width {width:.3g} > bounds' {f.hi - f.lo:.3g}")
            if width > abs(p[j]):
                flags.append("ci_wider_than_value")
                reasons.append(f"CI width {width:.3g} > value {abs(p[j]):.3g}")
            partners = [(fits[k].key, float(corr[j, k])) for k in range(n)
                        if k != j and abs(corr[j, k]) > CORRELATION_MAX]
            if partners:
                flags.append("correlated")
                reasons.append("correlated with " + ", ".join(f"{k} (r = {c:+.3f})" for k, c in partners))
        params[f.key] = {"value": float(p[j]), "lo": f.lo, "hi": f.hi, "coordinate":
                         "ln p" if f.log else "p / (HI - LO)", "std": float(sd[j]) if dof > 0 else None,
                         "ci95": ci, "max_elasticity": e_max, "identified": not flags,
                         "flags": flags, "reasons": reasons}
    return {"parameters": params, "elasticities": elast, "covariance": cov_p,
            "correlation": corr, "residual_variance": s2, "t_quantile": t, "rank": rank}


def _nan_none(a: np.ndarray) -> list:
    return [[None if not math.isfinite(v) else float(v) for v in row] for row in np.atleast_2d(a)]


def calibrate(scenario: str | dict[str, Any], targets: Sequence[Target] | str | Path,
              fits: Sequence[FitParam | str], sets: Sequence[str] = (), workers: int = 1,
              out: str | Path | None = None, progress: bool = True, max_evaluations: int = 40,
              scheduler: str | None = None, fmus: str = "pythonfmu") -> Calibration:
    """Fit ``fits`` to ``targets`` by bounded least squares over the scenario's runs.

    Parameters
    ----------
    scenario : str or dict
        A shipped scenario name, a TOML path or raw scenario data.
    targets : sequence of Target, or a CSV path (:func:`read_targets`)
        The measured quantities.
    fits : sequence of FitParam or ``KEY=LO:HI[:START]`` strings
        The fitted parameters (``--set`` names) with their bounds.
    sets : sequence of str
        ``--set`` overrides of every run (e.g. ``frame.damping=modal``).
    workers : int
        Dask worker processes for the runs (1: in this process).
    out : str or Path or None
        Folder for calibration.json, convergence.png and the parameter-set files.
    progress : bool
        One line per evaluation on stderr.
    max_evaluations : int
        The optimizer's limit of residual evaluations (each Jacobian adds one run a parameter).
    scheduler : str or None
        An existing Dask scheduler for the runs.
    fmus : str
        The FMU build the runs use (``pythonfmu`` or ``native``); calibration.json names it.

    Returns
    -------
    Calibration
        ``data`` is what calibration.json holds.
    """
    from orchestrator.cosim.output import claim

    for name, v in (("workers", workers), ("max_evaluations", max_evaluations)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise MdofError(f"calibrate: {name} = {v!r}: expected an integer >= 1")
    if isinstance(sets, str) or not all(isinstance(o, str) for o in sets):
        raise MdofError(f"calibrate: sets = {sets!r:.60}: expected a list of 'KEY=VALUE' strings")
    if isinstance(fits, str):
        fits = [fits]
    if not isinstance(fits, list | tuple) or not all(isinstance(f, str | FitParam) for f in fits):
        raise MdofError(f"calibrate: fits = {fits!r:.60}: expected a list of 'PARAM=LO:HI' "
                        "strings (or FitParam)")
    if not isinstance(targets, str | Path) and not (
            isinstance(targets, list | tuple) and all(isinstance(t, Target) for t in targets)):
        raise MdofError(f"calibrate: targets = {targets!r:.60}: expected a CSV path or a list "
                        "of Target")
    if out is None:
        return _calibrate(scenario, targets, fits, sets, workers, progress, max_evaluations,
                          scheduler, fmus)
    with claim(out):  # checked before the first run, held until the files are written
        try:
            cal = _calibrate(scenario, targets, fits, sets, workers, progress,
                             max_evaluations, scheduler, fmus)
        except FitInterrupted as exc:  # what was computed is kept: the evaluations so far
            with interrupt.shielded():
                write_text(Path(out) / "interrupted.json", json_text(exc.record) + "\n")
            raise Interrupted(exc.signum, f"{exc}: the evaluations so far in "
                                          f"{Path(out) / 'interrupted.json'}; no parameter set "
                                          "written (the fit did not finish)") from None
        write(cal, out)
    return cal


class FitInterrupted(Interrupted):
    """A signal stopped the fit; ``record``: what it had done (the evaluations so far)."""

    def __init__(self, signum: int, record: dict[str, Any]) -> None:
        self.record = record
        n = len(record["history"])
        super().__init__(signum, f"interrupted by {interrupt.signal_name(signum)} after {n} "
                                 f"evaluation{'s' * (n != 1)} ({record['runs']} runs)")


def _calibrate(scenario: str | dict[str, Any], targets: Sequence[Target] | str | Path,
               fits: Sequence[FitParam | str], sets: Sequence[str], workers: int,
               progress: bool, max_evaluations: int, scheduler: str | None,
               fmus: str = "pythonfmu") -> Calibration:
    from scipy.optimize import least_squares

    from orchestrator.sweep.batch import Batch

    t0 = time.perf_counter()
    tfile = None
    if isinstance(targets, str | Path):
        tfile = str(targets)
        targets = read_targets(targets)
    targets = list(targets)
    fits = [parse_fit(f) if isinstance(f, str) else f for f in fits]
    sets = list(sets)
    starts, reach = check_inputs(scenario, sets, fits, targets)
    z0 = np.array([f.to_z(starts[f.key]) for f in fits])
    zlo = np.array([f.to_z(f.lo) for f in fits])
    zhi = np.array([f.to_z(f.hi) for f in fits])
    with Batch(workers, scheduler, fmus) as batch:
        prob = _Problem(batch, scenario, sets, fits, targets, progress)
        jac_cache: dict[bytes, np.ndarray] = {}

        def jac(z: np.ndarray) -> np.ndarray:
            _, dy = prob.derivatives(z, zlo, zhi)
            jac_cache[np.asarray(z, float).tobytes()] = dy
            return (prob.sqrt_w / np.abs(prob.value))[:, None] * dy

        try:
            y0 = prob.outputs([z0])[0]
            opt = least_squares(prob.fun, z0, jac=jac, bounds=(zlo, zhi), method="trf",
                                x_scale=1.0, max_nfev=max_evaluations, xtol=XTOL, ftol=FTOL,
                                gtol=GTOL)
            z = np.asarray(opt.x, float)
            y, dy = prob.derivatives(z, zlo, zhi)
        except Interrupted as exc:
            best = min(prob.history, key=lambda h: h["cost"], default=None)
            raise FitInterrupted(exc.signum, {
                "scenario": scenario if isinstance(scenario, str) else str(
                    scenario.get("name", "scenario")),
                "sets": sets, "targets_file": tfile, "fits": [f.key for f in fits],
                "fmus": fmus, "interrupted": interrupt.signal_name(exc.signum),
                "runs": batch.runs, "best_so_far": best, "history": prob.history}) from None
        runs = batch.runs
    p = np.array(prob.params(z))
    r0, r = prob.residuals_of(y0), prob.residuals_of(y)
    n_w = int(np.sum(prob.sqrt_w > 0))
    dof = n_w - len(fits)
    st = statistics(fits, p, y, dy, r, prob.sqrt_w, prob.value, dof)
    for f in fits:
        st["parameters"][f.key]["start"] = starts[f.key]
    names = [f.key for f in fits]
    data: dict[str, Any] = {
        "scenario": scenario if isinstance(scenario, str) else str(scenario.get("name", "scenario")),
        "sets": sets, "targets_file": tfile, "workers": workers, "fmus": fmus,
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "fitted": {k: float(v) for f, v in zip(fits, p, strict=True) for k in f.keys},
        "apply_to": reach,
        "parameters": st["parameters"],
        "targets": [{"target": t.key, "variable": t.variable, "metric": t.metric,
                     "value": t.value, "weight": t.weight, "model_before": float(a),
                     "model_after": float(b), "error_before": float((a - t.value) / t.value),
                     "error_after": float((b - t.value) / t.value),
                     "residual_before": float(ra), "residual_after": float(rb)}
                    for t, a, b, ra, rb in zip(targets, y0, y, r0, r, strict=True)],
        "cost_before": 0.5 * float(r0 @ r0), "cost_after": 0.5 * float(r @ r),
        "dof": dof, "residual_variance": None if dof <= 0 else st["residual_variance"],
        "t_quantile": None if dof <= 0 else st["t_quantile"],
        "sensitivities": {
            "definition": "elasticity d ln y / d ln p at the optimum (forward differences)",
            "elasticity": {t.key: {k: float(e) for k, e in zip(names, row, strict=True)}
                           for t, row in zip(targets, st["elasticities"], strict=True)}},
        "covariance": {"parameters": names, "matrix": _nan_none(st["covariance"])},
        "correlation": {"parameters": names, "matrix": _nan_none(st["correlation"])},
        "identifiability": {"rules": RULES, "jacobian_rank": st["rank"],
                            "poorly_identified": [k for k in names
                                                  if not st["parameters"][k]["identified"]]},
        "optimizer": {"method": "scipy.optimize.least_squares (trf, bounds)",
                      "status": int(opt.status), "message": str(opt.message),
                      "evaluations": int(opt.nfev), "jacobians": int(opt.njev or 0),
                      "fd_step": FD_STEP},
        "runs": runs, "wall_time_s": time.perf_counter() - t0,
        "history": prob.history,
    }
    return Calibration(data)


# -- outputs ----------------------------------------------------------------------------------
def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v) if math.isfinite(v) else '"nan"'
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    if v is None:
        return '"none"'
    raise TypeError(f"cannot write {v!r} as TOML")


def parameter_set_files(cal: Calibration) -> dict[str, str]:
    """The fitted values as parameter-set files (docs/scenarios.md), one per component or set
    the fitted keys name: file name -> TOML text.

    A file applies to what its head reached in the calibrated scenario (a component, or the
    components of a parameter set: ``structure`` -> frame and controller), so a scenario uses
    it as it is. It also carries the calibration's ``--set`` values that reached all of those
    components (``frame.damping=modal``, or ``structure.damping=modal`` for the frame), so that
    applying it reproduces the calibrated model; its ``[source]`` table records the fit
    (values, intervals, verdicts).
    """
    d = cal.data
    reach = d.get("apply_to", {})
    heads: dict[str, dict[str, Any]] = {}
    for key in d["fitted"]:
        heads.setdefault(key.partition(".")[0], {})
    for own in (False, True):  # a set's values first, the head's own (which win) after
        for o in d["sets"]:
            k, _, v = o.partition("=")
            head, _, param = k.strip().partition(".")
            for h, values in heads.items():
                covers = set(reach.get(head, [head])) >= set(reach.get(h, [h]))
                if param and (head == h if own else head != h and covers):
                    values[param] = sc.parse_value(v.strip())
    files = {}
    for head, values in heads.items():
        params = {}
        for group, info in d["parameters"].items():
            for key in split_keys(group):
                h, _, param = key.strip().partition(".")
                if h != head:
                    continue
                values[param] = info["value"]
                params[param] = {"fitted_as": group, "value": info["value"], "ci95": info["ci95"] or [],
                                 "identified": info["identified"], "reasons": info["reasons"]}
        lines = [f"# fitted by mdof calibrate {d['scenario']} on {d['created']}",
                 "description = " + json.dumps(f"{head} parameters fitted to the targets of "
                                               f"{d['scenario']}"),
                 f"apply_to = {_toml_value(reach.get(head, [head]))}", "", "[values]"]
        lines += [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in values.items()]
        lines += ["", "[source]", f"scenario = {json.dumps(d['scenario'])}",
                  f"targets = {json.dumps(Path(d['targets_file']).name if d['targets_file'] else '')}",
                  f"sets = {_toml_value(d['sets'])}", f"cost = {_toml_value(d['cost_after'])}",
                  f"created = {json.dumps(d['created'])}", "", "[source.parameters]"]
        lines += [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in params.items()]
        files[f"parameter-set-{head}.toml"] = "\n".join(lines) + "\n"
    return files


def plot_convergence(cal: Calibration, path: Path) -> None:
    """convergence.png: the cost and each parameter (relative to its start) per evaluation."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = cal.data["history"]
    ev = [e["evaluation"] for e in h]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    a1.semilogy(ev, [max(e["cost"], 1e-300) for e in h], "o-")
    a1.set_ylabel("cost = 1/2 sum r^2")
    for k, info in cal.data["parameters"].items():
        s = info["start"]
        a2.plot(ev, [e["parameters"][k] / s if s else e["parameters"][k] for e in h], "o-",
                label=k + ("" if info["identified"] else " (poorly identified)"))
    a2.set_ylabel("value / start")
    a2.set_xlabel("evaluation (the Jacobians' runs not shown)")
    a2.legend(fontsize=8)
    for a in (a1, a2):
        a.grid(alpha=0.3)
    fig.suptitle(f"calibration of {cal.data['scenario']}: {cal.data['runs']} runs")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write(cal: Calibration, out: str | Path) -> Path:
    """calibration.json, convergence.png and parameter-set-*.toml into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "calibration.json", cal.to_json() + "\n")
    plot_convergence(cal, out / "convergence.png")
    for name, text in parameter_set_files(cal).items():
        write_text(out / name, text)
    return out
