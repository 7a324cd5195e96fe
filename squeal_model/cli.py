"""The ``squeal`` command line: the only module of the core that prints.

Errors go to stderr as one line ``squeal: error: ...`` with a non-zero exit status:
2 for bad arguments or inputs, 1 when the model has no answer (no equilibrium).

Other packages add commands through the entry-point group ``squeal.commands``: each
entry point is a function ``register(subcommands)`` that adds its parser to the
``argparse`` sub-parsers and sets ``handler`` (a function of the parsed arguments)
with ``set_defaults``. ``squeal fmu build`` comes from the ``fmu`` package this way,
so the core never imports it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Callable, Sequence
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from .analysis import analyse, mu_grid, sweep
from .correlated import KERNELS, MARGINALS, validate_field_tolerance
from .errors import EquilibriumError, InvalidParameterError, SquealError
from .field_source import CorrelatedField, FieldSpec, FileField, PatchField, resolve_field, study_fields
from .modes import DEFAULT_INSTABILITY_TOLERANCE, DOF_NAMES
from .montecarlo import DEFAULT_AUDIBLE_VELOCITY_M_PER_S, StudyPoint, run_study, run_transient_study
from .params import ModelParams, make_params, preset_names
from .results import Sweep
from .sensitivity import Sensitivity, sensitivity
from .transient import DEFAULT_OUTPUT_RATE_HZ, DEFAULT_PERTURBATION_M, TransientResult, transient

__all__ = ["COMMAND_GROUP", "main"]

#: Entry-point group of the commands other packages add to ``squeal``.
COMMAND_GROUP = "squeal.commands"


class _UsageError(Exception):
    """A command-line input is unusable (exit status 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise _UsageError(message)


def _whole_number(minimum: int, what: str) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected a {what} whole number, got {value}")
        return value

    return parse


_positive_int = _whole_number(1, "positive")
_non_negative_int = _whole_number(0, "non-negative")


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _field_tolerance(text: str) -> float:
    """``--field-tolerance``: a finite number, ``0 <= T < 1`` (the core's rule and words)."""
    try:
        return validate_field_tolerance(_finite(text))
    except InvalidParameterError as exc:
        raise argparse.ArgumentTypeError(exc.message) from None


def _add_model_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", default="paper", help=f"parameter preset: {', '.join(preset_names())} (default paper)")
    p.add_argument("--params", type=Path, metavar="FILE.json", help="JSON object of parameter overrides (SI units)")
    p.add_argument(
        "--tolerance",
        type=_finite,
        default=DEFAULT_INSTABILITY_TOLERANCE,
        help="a mode is unstable when its growth rate exceeds TOLERANCE * |s| (default 1e-6)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _add_field_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--field", type=Path, metavar="FILE", help="cell Young moduli (Pa), .npy or CSV of shape (nz, nx)")
    p.add_argument("--sigma-mpa", type=_finite, help="standard deviation of a random patch field (MPa)")
    p.add_argument("--patch-mm", type=_finite, help="patch edge of a random field (mm)")
    p.add_argument("--seed", type=_non_negative_int, help="seed of a random field (default 0)")
    _add_correlated_args(p)


# -- correlated fields (spec section 11) --
def _add_correlated_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--kernel", choices=KERNELS, help="correlated random field with this kernel (instead of patches)")
    p.add_argument("--correlation-mm", type=_finite, help="correlation length l of the kernel (mm)")
    p.add_argument("--marginal", choices=MARGINALS, help="law of the cell modulus (default truncnormal)")
    p.add_argument(
        "--field-tolerance",
        type=_field_tolerance,
        metavar="T",
        help="error allowed on every covariance entry of a correlated field, 0 <= T < 1 (default 0: exact); "
        "faster, and the result names T and the bound reached",
    )


def _random_point(args: argparse.Namespace, *, mu: float, samples: int, seed: int) -> StudyPoint:
    """The study point of ``--sigma-mpa`` with ``--patch-mm`` or ``--kernel/--correlation-mm/--marginal``."""
    correlated = [args.kernel, args.correlation_mm, args.field_tolerance]
    if args.patch_mm is not None:
        if any(v is not None for v in correlated) or args.marginal is not None:
            raise _UsageError(
                "--patch-mm cannot be combined with --kernel/--correlation-mm/--marginal/--field-tolerance"
            )
        return StudyPoint(
            mu=mu, sigma_pa=args.sigma_mpa * 1e6, patch_m=args.patch_mm * 1e-3, n_samples=samples, seed=seed
        )
    if args.kernel is None or args.correlation_mm is None:
        if args.marginal is not None or any(v is not None for v in correlated):
            raise _UsageError("a correlated field needs both --kernel and --correlation-mm")
        raise _UsageError("a random field needs --patch-mm, or --kernel and --correlation-mm")
    return StudyPoint(
        mu=mu,
        sigma_pa=args.sigma_mpa * 1e6,
        kernel=args.kernel,
        correlation_m=args.correlation_mm * 1e-3,
        marginal=args.marginal or "truncnormal",
        n_samples=samples,
        seed=seed,
        field_tolerance=0.0 if args.field_tolerance is None else args.field_tolerance,
    )


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="squeal", description="Pin-on-disc squeal model (Magnier, Brunel & Dufrénoy 2014).")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("analyse", help="static equilibrium and complex modes at one friction coefficient")
    _add_model_args(p)
    p.add_argument("--mu", type=_finite, default=0.3, help="friction coefficient (default 0.3)")
    _add_field_args(p)

    p = sub.add_parser("sweep", help="modes over a range of friction coefficients, with the lock-in windows")
    _add_model_args(p)
    p.add_argument("--mu-start", type=_finite, required=True)
    p.add_argument("--mu-stop", type=_finite, required=True)
    p.add_argument("--mu-step", type=_finite, required=True)
    p.add_argument(
        "--precision", type=_finite, default=1e-4, help="window edges on the multiples of PRECISION (default 1e-4)"
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar of long sweeps")
    _add_field_args(p)

    p = sub.add_parser("study", help="Monte-Carlo study over random stiffness fields")
    _add_model_args(p)
    p.add_argument("--mu", type=_finite, required=True, help="friction coefficient")
    p.add_argument("--sigma-mpa", type=_finite, required=True, help="standard deviation of the modulus (MPa)")
    p.add_argument("--patch-mm", type=_finite, help="patch edge (mm), or use --kernel and --correlation-mm")
    _add_correlated_args(p)
    p.add_argument("--samples", type=_positive_int, required=True, help="number of random fields")
    p.add_argument("--seed", type=_non_negative_int, required=True, help="seed of the study")
    p.add_argument("--workers", type=_positive_int, default=1, help="processes (default 1)")
    p.add_argument("--batch-size", type=_positive_int, default=1024, help="samples per vectorised batch")
    p.add_argument("--histogram-bins", type=_positive_int, help="add frequency histograms to the JSON")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument(
        "--transient-max-ms",
        type=_finite,
        metavar="D",
        help="also run each sample's nonlinear transient until its first peak or D ms (spec section 15); "
        "the transients run on two threads, or on --workers threads when that is more than 1",
    )
    p.add_argument(
        "--audible-velocity-m-per-s",
        type=_finite,
        default=None,
        metavar="V",
        help=f"with --transient-max-ms: a sample is audible when its peak disc velocity exceeds V "
        f"(default {DEFAULT_AUDIBLE_VELOCITY_M_PER_S:g})",
    )

    # -- random fields to a file (spec sections 5 and 11) --
    p = sub.add_parser("field", help="write the random fields of a study to a .npy file, shape (samples, nz, nx), Pa")
    p.add_argument("--preset", default="paper", help=f"parameter preset: {', '.join(preset_names())} (default paper)")
    p.add_argument("--params", type=Path, metavar="FILE.json", help="JSON object of parameter overrides (SI units)")
    p.add_argument("--sigma-mpa", type=_finite, required=True, help="standard deviation of the modulus (MPa)")
    p.add_argument("--patch-mm", type=_finite, help="patch edge (mm), or use --kernel and --correlation-mm")
    _add_correlated_args(p)
    p.add_argument("--seed", type=_non_negative_int, required=True, help="seed of the study")
    p.add_argument("--samples", type=_positive_int, required=True, help="number of fields (samples 0 .. K-1)")
    p.add_argument("--out", type=Path, required=True, metavar="F.npy", help="output file (.npy)")

    # -- sensitivity (spec section 13) --
    p = sub.add_parser("sensitivity", help="derivative of the lock-in pair's growth rate or gap per column modulus")
    _add_model_args(p)
    p.add_argument("--mu", type=_finite, required=True, help="friction coefficient")
    _add_field_args(p)
    p.add_argument(
        "--pair",
        metavar="A,B",
        help="the two modes, by DOF name: disc, pad_translation, pad_tilt "
        "(default: the pair that coalesces in the homogeneous mu sweep)",
    )
    p.add_argument("--out", type=Path, metavar="DIR", help="also write sensitivity.png and sensitivity.csv to DIR")

    # -- nonlinear transient (spec section 15) --
    p = sub.add_parser("transient", help="nonlinear time response from the perturbed equilibrium (growth, saturation)")
    _add_model_args(p)
    p.add_argument("--mu", type=_finite, required=True, help="friction coefficient at t = 0")
    p.add_argument(
        "--mu-ramp",
        type=_ramp,
        metavar="T0:MU0,T1:MU1,...",
        help="piecewise-linear mu(t) after t = 0 (times in ms; constant after the last point)",
    )
    p.add_argument(
        "--support-displacement-ramp",
        type=_ramp,
        metavar="T0:U0,T1:U1,...",
        help="piecewise-linear support displacement u(t) after t = 0 (times in ms, U in m)",
    )
    p.add_argument("--duration-ms", type=_finite, required=True, help="length of the run (ms)")
    p.add_argument(
        "--perturbation-m",
        type=_finite,
        default=DEFAULT_PERTURBATION_M,
        help=f"disc displacement added to the equilibrium at t = 0 (m, default {DEFAULT_PERTURBATION_M:g})",
    )
    p.add_argument(
        "--output-rate-hz",
        type=_finite,
        default=DEFAULT_OUTPUT_RATE_HZ,
        help=f"rate of the time series (Hz, default {DEFAULT_OUTPUT_RATE_HZ:g})",
    )
    _add_field_args(p)
    p.add_argument("--out", type=Path, metavar="DIR", help="write timeseries.csv and transient.png/.pdf to DIR")

    p = sub.add_parser("reproduce", help="make every figure of the paper, its data and a report of the targets")
    p.add_argument("--out", type=Path, required=True, metavar="DIR")
    p.add_argument("--samples", type=_positive_int, default=1000, help="samples per study point (default 1000)")
    p.add_argument("--workers", type=_positive_int, default=1, help="processes (default 1)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")

    p = sub.add_parser("calibrate", help="fit parameters to the paper's homogeneous results")
    p.add_argument("--preset", default="paper", help="starting preset (default paper)")
    p.add_argument("--params", type=Path, metavar="FILE.json", help="JSON object of parameter overrides")
    p.add_argument(
        "--fit",
        nargs="+",
        metavar="NAME",
        help="parameters to fit (default disc_stiffness_n_per_m pad_inertia_kg_m2 friction_arm_m pad_offset_m)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")

    # -- uncertainty propagation (spec section 16) --
    p = sub.add_parser("uq", help="probability of squeal over design tolerances, Sobol' indices, rare events")
    p.add_argument("--spec", type=Path, required=True, metavar="F.json", help="the uncertainty description (JSON)")
    p.add_argument("--method", choices=("mc", "qmc", "sobol", "subset", "pce"), default="mc")
    p.add_argument("--samples", type=_positive_int, required=True, help="samples (sobol: base; subset: per level)")
    p.add_argument("--seed", type=_non_negative_int, required=True, help="seed of the inputs and the fields")
    p.add_argument("--workers", type=_positive_int, default=1, help="processes (default 1; the same result)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--out", type=Path, metavar="DIR", help="write report.md, figures (PNG + PDF) and samples.csv")

    for name, handler in _COMMANDS.items():
        sub.choices[name].set_defaults(handler=handler)
    for ep in sorted(entry_points(group=COMMAND_GROUP), key=lambda e: e.name):
        try:
            register: Callable[[Any], None] = ep.load()
        except ImportError:
            continue  # the package that provides the command is not importable here
        register(sub)
    return parser


def _ramp(text: str) -> list[tuple[float, float]]:
    """``"T0:V0,T1:V1,..."`` (times in ms) as ``[(t_s, value), ...]``."""
    points = []
    for item in text.split(","):
        parts = item.strip().split(":")
        if len(parts) != 2:
            raise argparse.ArgumentTypeError(f"expected T:VALUE pairs separated by commas, got {item.strip()!r}")
        try:
            t_ms, value = float(parts[0]), float(parts[1])
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected numbers in {item.strip()!r}") from None
        if not (math.isfinite(t_ms) and math.isfinite(value)):
            raise argparse.ArgumentTypeError(f"expected finite numbers in {item.strip()!r}")
        points.append((t_ms * 1e-3, value))
    return points


def _load_params(args: argparse.Namespace) -> ModelParams:
    overrides: dict[str, Any] = {}
    if args.params is not None:
        try:
            text = args.params.read_text(encoding="utf-8")
        except OSError as exc:
            raise _UsageError(f"--params {str(args.params)!r}: cannot read the file ({exc.strerror})") from None
        try:
            overrides = json.loads(text)
        except json.JSONDecodeError as exc:
            raise _UsageError(f"--params {str(args.params)!r}: not valid JSON ({exc})") from None
        if not isinstance(overrides, dict):
            raise _UsageError(f"--params {str(args.params)!r}: expected a JSON object of parameter names")
    return make_params(args.preset, overrides)


def _field_spec(args: argparse.Namespace) -> FieldSpec | None:
    random = [args.sigma_mpa, args.patch_mm, args.seed]
    if args.field is not None:
        if any(v is not None for v in random):
            raise _UsageError("--field cannot be combined with --sigma-mpa/--patch-mm/--seed")
        return FileField(args.field)
    if args.sigma_mpa is None and args.patch_mm is None:
        if args.seed is not None:
            raise _UsageError("--seed needs --sigma-mpa and --patch-mm")
        return None
    if args.sigma_mpa is None or args.patch_mm is None:
        raise _UsageError("a random field needs both --sigma-mpa and --patch-mm")
    return PatchField(sigma_pa=args.sigma_mpa * 1e6, patch_m=args.patch_mm * 1e-3, seed=args.seed or 0)


def _field(args: argparse.Namespace, params: ModelParams) -> np.ndarray | None:
    """The cell moduli of the field options; ``args.field_report``: what a result that used a tolerance adds."""
    args.field_report = {}
    if args.kernel is not None or args.correlation_mm is not None or args.marginal is not None:
        if args.field is not None:
            raise _UsageError("--field cannot be combined with --kernel/--correlation-mm/--marginal")
        if args.sigma_mpa is None:
            raise _UsageError("a correlated field needs --sigma-mpa")
        point = _random_point(args, mu=0.0, samples=1, seed=args.seed or 0)  # checks the combination
        assert point.kernel is not None and point.correlation_m is not None
        # sample 0 of the study with this seed (squeal field writes the same)
        spec = CorrelatedField(
            point.sigma_pa,
            point.kernel,
            point.correlation_m,
            point.marginal,
            point.seed,
            field_tolerance=point.field_tolerance,
        )
        modulus, args.field_report = spec.modulus_and_report(params)
        return modulus
    if args.field_tolerance is not None:
        raise _UsageError("--field-tolerance applies to correlated fields (--kernel and --correlation-mm)")
    return resolve_field(params, _field_spec(args))


def _progress_bar(total: int, unit: str) -> Any:
    """A tqdm bar on stderr (hidden when stderr is not a terminal), or ``None`` without tqdm (``plots`` extra)."""
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, unit=unit, file=sys.stderr, leave=False, disable=None)


def _print_tolerance(report: dict[str, Any]) -> None:
    """The line a text result that used ``--field-tolerance`` ends with."""
    if report:
        print(
            f"  field tolerance {report['field_tolerance']:g}: every covariance entry of the field within "
            f"{report['covariance_error_bound']:.3g} of rho"
        )


def _print_analysis(d: dict[str, Any]) -> None:
    state = "UNSTABLE (mode lock-in)" if d["unstable"] else "stable"
    print(f"mu = {d['mu']:g}: {state}")
    print(f"  normal force   {d['normal_force_n']:10.2f} N")
    print(f"  contact length {d['contact_length_m'] * 1e3:10.2f} mm")
    print(f"  max pressure   {d['max_pressure_pa'] / 1e6:10.3f} MPa")
    print("                                               participation (fraction of kinetic energy)")
    print("  mode  frequency_Hz  growth_1/s   damping       disc  pad_tr  pad_tilt")
    for i, m in enumerate(d["modes"], start=1):
        p = m["participation"]
        flag = "  unstable" if m["unstable"] else ""
        growth = _no_negative_zero(m["growth_rate_per_s"])
        damping = m["damping_ratio"] if abs(m["damping_ratio"]) >= 5e-15 else 0.0
        print(
            f"  {i:4d}  {m['frequency_hz']:12.2f}  {growth:10.3f}  {damping:+.2e}"
            f"    {p['disc']:6.3f}  {p['pad_translation']:6.3f}  {p['pad_tilt']:8.3f}{flag}"
        )


def _cmd_analyse(args: argparse.Namespace) -> None:
    params = _load_params(args)
    result = analyse(params, mu=args.mu, modulus_pa=_field(args, params), tolerance=args.tolerance).to_dict()
    result.update(args.field_report)
    if args.json:
        print(json.dumps(result))
    else:
        _print_analysis(result)
        _print_tolerance(args.field_report)


#: Sweeps with more points than this show a progress bar (unless --no-progress).
_SWEEP_PROGRESS_POINTS = 20_000


def _cmd_sweep(args: argparse.Namespace) -> None:
    params = _load_params(args)
    mus = mu_grid(args.mu_start, args.mu_stop, args.mu_step)
    modulus = _field(args, params)
    bar = None if args.no_progress or mus.size < _SWEEP_PROGRESS_POINTS else _progress_bar(mus.size, "point")
    try:
        result = sweep(
            params,
            mus,
            modulus_pa=modulus,
            tolerance=args.tolerance,
            precision=args.precision,
            progress=None if bar is None else (lambda done, total: bar.update(done - bar.n)),
        )
    except MemoryError:
        raise _UsageError(
            f"a sweep of {mus.size} friction coefficients does not fit in this machine's memory; use a larger --mu-step"
        ) from None
    finally:
        if bar is not None:
            bar.close()
    if args.json:
        _print_sweep_json(result, args.field_report)
        return
    names = [n for n in DOF_NAMES if n in result.branch_names]
    freq = [result.branch(n, result.frequency_hz) for n in names]
    growth = result.growth_rate_per_s.max(axis=1)
    headers = [f"f_{n}_Hz" for n in names]
    width = max(len(h) for h in headers) + 2  # right-aligned columns, always at least two spaces apart
    print("      mu  state   " + "".join(f"{h:>{width}s}" for h in headers) + "  max_growth_1/s")
    for i in range(len(result)):
        state = "UNSTABLE" if result.unstable[i] else "stable"
        columns = "".join(f"{f[i]:{width}.1f}" for f in freq)
        print(f"  {result.mu[i]:6.4f}  {state:8s}{columns}  {_no_negative_zero(growth[i]):14.3f}")
    if not result.lock_in:
        print("no mode lock-in in this range")
    for w in result.lock_in:
        print(f"lock-in for {w.mu_start:.4f} <= mu <= {w.mu_end:.4f}: {' + '.join(w.modes)}")


def _no_negative_zero(value: float) -> float:
    """``value`` with ``-0.0`` (and what prints as ``-0.000``) turned into ``0.0``."""
    return 0.0 if abs(value) < 5e-4 else value


def _print_sweep_json(result: Sweep, extra: dict[str, Any]) -> None:
    """The ``sweep --json`` object, written point by point (a long sweep never becomes one big string)."""
    out = sys.stdout
    out.write('{"points": [')
    for i, point in enumerate(result.points):
        out.write((", " if i else "") + json.dumps(point.to_dict()))
    branches = [
        {"name": name, "mode_index": result.branch_mode[:, b].tolist()} for b, name in enumerate(result.branch_names)
    ]
    out.write('], "branches": ' + json.dumps(branches))
    out.write(', "lock_in": ' + json.dumps([w.to_dict() for w in result.lock_in]))
    out.write("".join(f", {json.dumps(k)}: {json.dumps(v)}" for k, v in extra.items()) + "}\n")


def _cmd_study(args: argparse.Namespace) -> None:
    params = _load_params(args)
    point = _random_point(args, mu=args.mu, samples=args.samples, seed=args.seed)
    if args.transient_max_ms is not None:
        _transient_study(args, params, point)
        return
    if args.audible_velocity_m_per_s is not None:
        raise _UsageError("--audible-velocity-m-per-s needs --transient-max-ms")
    bar = None if args.no_progress else _progress_bar(args.samples, "sample")
    progress = None if bar is None else (lambda done, total: bar.update(done - bar.n))

    try:
        result = run_study(
            params,
            point,
            tolerance=args.tolerance,
            batch_size=args.batch_size,
            workers=args.workers,
            progress=progress,
            histogram_bins=args.histogram_bins,
        )
    finally:
        if bar is not None:
            bar.close()
    d = result.to_dict()
    if args.json:
        print(json.dumps(d))
        return
    lo, hi = d["ci95"]
    print(
        f"{d['unstable']} of {d['samples']} samples unstable ({100 * d['unstable_fraction']:.1f} %, "
        f"95 % CI {100 * lo:.1f}-{100 * hi:.1f} %)"
    )
    print("  mode      min_Hz     p05_Hz     p50_Hz    mean_Hz     p95_Hz     max_Hz")
    for i, m in enumerate(d["modes"], start=1):
        s = m["frequency_hz"]
        print(
            f"  {i:4d} {s['min']:10.1f} {s['p05']:10.1f} {s['p50']:10.1f} {s['mean']:10.1f} "
            f"{s['p95']:10.1f} {s['max']:10.1f}"
        )
    _print_tolerance({k: d[k] for k in ("field_tolerance", "covariance_error_bound") if k in d})


def _transient_study(args: argparse.Namespace, params: ModelParams, point: StudyPoint) -> None:
    """``squeal study --transient-max-ms``: the modal study and each sample's transient (threads: --workers)."""
    if args.transient_max_ms <= 0:
        raise _UsageError(f"--transient-max-ms must be positive, got {args.transient_max_ms:g}")
    bar = None if args.no_progress else _progress_bar(args.samples, "sample")
    progress = None if bar is None else (lambda done, total: bar.update(done - bar.n))
    limit = DEFAULT_AUDIBLE_VELOCITY_M_PER_S if args.audible_velocity_m_per_s is None else args.audible_velocity_m_per_s
    try:
        result = run_transient_study(
            params,
            point,
            max_duration_s=args.transient_max_ms * 1e-3,
            audible_velocity_m_per_s=limit,
            tolerance=args.tolerance,
            batch_size=args.batch_size,
            threads=args.workers if args.workers > 1 else None,
            progress=progress,
            histogram_bins=args.histogram_bins,
        )
    finally:
        if bar is not None:
            bar.close()
    d = result.to_dict()
    if args.json:
        print(json.dumps(d))
        return
    t = d["transient"]
    lo, hi = d["ci95"]
    print(
        f"{d['unstable']} of {d['samples']} samples unstable ({100 * d['unstable_fraction']:.1f} %, "
        f"95 % CI {100 * lo:.1f}-{100 * hi:.1f} %)"
    )
    alo, ahi = t["audible_ci95"]
    print(
        f"{t['audible']} audible (peak disc velocity > {t['audible_velocity_m_per_s']:g} m/s): "
        f"{100 * t['audible_fraction']:.1f} %, 95 % CI {100 * alo:.1f}-{100 * ahi:.1f} %"
    )
    print(f"  unstable but quiet (saturated below the threshold): {t['unstable_quiet']}")
    within = f"{t['max_duration_s'] * 1e3:g} ms"
    print(f"  unstable, not saturated within {within} (counted apart): {t['unstable_unsaturated']}")
    pv = t["unstable_peak_velocity_m_per_s"]
    if pv is not None:
        print(
            f"  peak disc velocity of the unstable samples (m/s): p05 {pv['p05']:.3g}  p50 {pv['p50']:.3g}  "
            f"p95 {pv['p95']:.3g}"
        )


#: Samples per chunk written by ``squeal field`` (bounds memory).
_FIELD_CHUNK = 64


def _cmd_field(args: argparse.Namespace) -> None:
    params = _load_params(args)
    point = _random_point(args, mu=0.0, samples=args.samples, seed=args.seed)
    point.validate(params)
    if args.out.suffix != ".npy":
        raise _UsageError(f"--out {str(args.out)!r}: the file name must end in .npy")
    try:
        out = np.lib.format.open_memmap(
            args.out, mode="w+", dtype=np.float64, shape=(args.samples, params.nz, params.nx)
        )
    except OSError as exc:
        raise _UsageError(f"--out {str(args.out)!r}: cannot write the file ({exc.strerror})") from None
    source = study_fields(  # the core's one field source: the fields a study with this seed draws
        sigma_pa=point.sigma_pa,
        seed=point.seed,
        patch_m=point.patch_m,
        kernel=point.kernel,
        correlation_m=point.correlation_m,
        marginal=point.marginal,
        field_tolerance=point.field_tolerance,
    )
    for a in range(0, args.samples, _FIELD_CHUNK):
        b = min(args.samples, a + _FIELD_CHUNK)
        out[a:b] = source.cells(params, a, b)
    out.flush()
    del out
    print(f"{args.samples} fields of shape ({params.nz}, {params.nx}) in Pa written to {args.out}")
    if isinstance(source, CorrelatedField):
        _print_tolerance(source.tolerance_report(params))


def _cmd_sensitivity(args: argparse.Namespace) -> None:
    params = _load_params(args)
    field = _field(args, params)
    result = sensitivity(params, mu=args.mu, modulus_pa=field, pair=args.pair, tolerance=args.tolerance)
    if args.out is not None:
        _write_sensitivity(args.out, params, result, analyse(params, mu=args.mu, modulus_pa=field).equilibrium)
    if args.json:
        print(json.dumps({**result.to_dict(), **args.field_report}))
        return
    a, b = result.pair
    if result.quantity == "growth_rate":
        print(f"mu = {result.mu:g}: {a} + {b} locked in, growth rate Q = {result.value:.4f} 1/s")
        unit = "1/s"
    else:
        print(f"mu = {result.mu:g}: {a} + {b} not locked in, frequency gap Q = {result.value:.4f} Hz")
        unit = "Hz"
    dq = result.column_sensitivity_per_pa * 1e6
    active = np.flatnonzero(result.active)
    x_mm = params.column_x_m * 1e3
    print(f"  active columns {active.size} of {params.nx} (x = {x_mm[active[0]]:.2f} to {x_mm[active[-1]]:.2f} mm)")
    print(f"  dQ/dE per column ({unit} per MPa of every cell of the column):")
    thirds = np.array_split(np.arange(params.nx), 3)
    for name, cols in zip(("leading third", "middle third", "trailing third"), thirds, strict=True):
        print(f"    {name:15s} sum {dq[cols].sum():+.4e}  ({x_mm[cols[0]]:.2f} to {x_mm[cols[-1]]:.2f} mm)")
    top = np.argsort(-np.abs(dq))[:3]
    for j in top:
        print(f"    column {j:5d} at x = {x_mm[j]:7.2f} mm: {dq[j]:+.4e}")
    if result.separation < 1e-3:
        print(f"  note: the pair is within {result.separation:.1e} of coalescence, where dQ/dE is singular")


def _write_sensitivity(out: Path, params: ModelParams, result: Sensitivity, equilibrium: Any) -> None:
    """Write ``sensitivity.csv`` and ``sensitivity.png`` (the profile over x above the pressure map) to ``out``."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise _UsageError(
            f"squeal sensitivity --out needs the plots extra ({exc.name or exc} is missing): "
            "pip install 'squeal[plots]'"
        ) from None
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _UsageError(f"--out {str(out)!r}: cannot create the directory ({exc.strerror})") from None
    x_mm = params.column_x_m * 1e3
    unit = "1/s" if result.quantity == "growth_rate" else "Hz"
    rows = ["column,x_m,active,dq_de_per_pa"] + [
        f"{j},{x:.9g},{int(a)},{v:.12g}"
        for j, (x, a, v) in enumerate(
            zip(params.column_x_m, result.active, result.column_sensitivity_per_pa, strict=True)
        )
    ]
    try:
        (out / "sensitivity.csv").write_text("\n".join(rows) + "\n", encoding="utf-8")
    except OSError as exc:
        raise _UsageError(f"--out {str(out)!r}: cannot write sensitivity.csv ({exc.strerror})") from None
    fig = Figure(figsize=(7.0, 5.5), layout="constrained")
    FigureCanvasAgg(fig)
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(1.2, 1.0))
    top.axhline(0.0, color="0.6", linewidth=0.8)
    top.plot(x_mm, result.column_sensitivity_per_pa * 1e6, color="C3")
    what = "growth rate" if result.quantity == "growth_rate" else "frequency gap"
    top.set_ylabel(f"dQ/dE_j ({unit} per MPa)")
    top.set_title(
        f"{' + '.join(result.pair)} at mu = {result.mu:g}: Q = {what} = {result.value:.4g} {unit}", fontsize=10
    )
    dx = params.dx_m * 1e3
    extent = (x_mm[0] - dx / 2, x_mm[-1] + dx / 2, 0.0, params.pad_width_m * 1e3)
    image = bottom.imshow(equilibrium.pressure_pa / 1e6, origin="lower", aspect="auto", extent=extent, cmap="viridis")
    fig.colorbar(image, ax=bottom, label="pressure (MPa)", location="bottom", shrink=0.6)
    bottom.set_xlabel("x (mm), leading edge left")
    bottom.set_ylabel("z (mm)")
    try:
        fig.savefig(out / "sensitivity.png", dpi=120)
    except OSError as exc:
        raise _UsageError(f"--out {str(out)!r}: cannot write sensitivity.png ({exc.strerror})") from None


def _cmd_transient(args: argparse.Namespace) -> None:
    params = _load_params(args)
    modulus = _field(args, params)
    if args.out is not None:
        _plots_available("transient --out")
    result = transient(
        params,
        mu=args.mu,
        duration_s=args.duration_ms * 1e-3,
        modulus_pa=modulus,
        perturbation_m=args.perturbation_m,
        mu_ramp=args.mu_ramp,
        support_displacement_ramp=args.support_displacement_ramp,
        output_rate_hz=args.output_rate_hz,
        tolerance=args.tolerance,
    )
    if args.out is not None:
        _write_transient(args.out, result)
    d = result.summary()
    if args.json:
        print(json.dumps(d))
        return
    fit = d["growth_rate_fit_per_s"]
    print(f"transient at mu = {d['mu']:g} over {d['duration_s'] * 1e3:g} ms (perturbation {d['perturbation_m']:g} m)")
    print(f"  modes' largest growth rate {d['cea_growth_rate_per_s']:10.2f} 1/s")
    print(f"  fitted envelope growth     {'-' if fit is None else f'{fit:10.2f}':>10} 1/s")
    print(
        f"  first peak                 {d['first_peak_disc_displacement_m']:10.4g} m at "
        f"{d['first_peak_time_s'] * 1e3:.2f} ms"
    )
    print(f"  peak disc velocity         {d['peak_disc_velocity_m_per_s']:10.4g} m/s")
    print(f"  RMS disc velocity          {d['rms_disc_velocity_m_per_s']:10.4g} m/s (last half)")
    print(
        f"  columns in contact         {d['min_contact_columns']:10d} at least, "
        f"{d['equilibrium_contact_columns']} at equilibrium{' (separated)' if d['separated'] else ''}"
    )
    if d["dominant_frequency_hz"] is not None:
        branch = f" ({d['dominant_branch']} branch)" if d["dominant_branch"] else ""
        print(f"  dominant frequency         {d['dominant_frequency_hz']:10.1f} Hz{branch}")


#: Header of ``timeseries.csv`` (SI units).
TIMESERIES_HEADER = "t_s,y_d_m,y_p_m,phi_rad,v_d_m_per_s,v_p_m_per_s,omega_rad_per_s,normal_force_n,contact_columns"


def _plots_available(command: str) -> None:
    try:
        import matplotlib  # noqa: F401
    except ImportError as exc:
        raise _UsageError(
            f"squeal {command} needs the plots extra ({exc.name or exc} is missing): pip install 'squeal[plots]'"
        ) from None


def _write_transient(out: Path, r: TransientResult) -> None:
    """Write ``timeseries.csv`` (17 significant digits) and ``transient.png`` (300 dpi) / ``transient.pdf``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _UsageError(f"--out {str(out)!r}: cannot create the directory ({exc.strerror})") from None
    table = np.column_stack([r.t_s, r.q, r.q_dot, r.normal_force_n])
    lines = [TIMESERIES_HEADER]
    lines += [
        ",".join(f"{v:.17g}" for v in row) + f",{int(c)}"
        for row, c in zip(table.tolist(), r.contact_columns.tolist(), strict=True)
    ]
    try:
        (out / "timeseries.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    except OSError as exc:
        raise _UsageError(f"--out {str(out)!r}: cannot write timeseries.csv ({exc.strerror})") from None
    fig = Figure(figsize=(7.0, 7.0), layout="constrained")
    FigureCanvasAgg(fig)
    top, middle, bottom = fig.subplots(3, 1, sharex=True, height_ratios=(1.4, 1.0, 1.0))
    t_ms = r.t_s * 1e3
    top.plot(t_ms, (r.q[:, 0] - r.y_d_eq_m) * 1e9, color="C0", linewidth=0.4, label="y_d - y_d,eq")
    top.plot(r.extreme_t_s * 1e3, r.envelope_m * 1e9, color="C3", linewidth=1.0, label="envelope")
    top.plot(r.extreme_t_s * 1e3, -r.envelope_m * 1e9, color="C3", linewidth=1.0)
    top.axvline(r.first_peak_time_s * 1e3, color="0.5", linewidth=0.8, linestyle="--", label="first peak")
    top.set_ylabel("disc displacement (nm)")
    top.legend(loc="upper left", fontsize=8)
    fit = "-" if r.growth_rate_fit_per_s is None else f"{r.growth_rate_fit_per_s:.1f}"
    top.set_title(
        f"mu = {r.mu0:g}: modes {r.cea_growth_rate_per_s:.1f} 1/s, envelope {fit} 1/s, "
        f"first peak {r.first_peak_disc_displacement_m:.3g} m",
        fontsize=10,
    )
    middle.plot(t_ms, r.contact_length_m * 1e3, color="C2", linewidth=0.6)
    middle.set_ylabel("contact length (mm)")
    bottom.plot(t_ms, r.normal_force_n, color="C1", linewidth=0.6)
    bottom.set_ylabel("normal force (N)")
    bottom.set_xlabel("time (ms)")
    for name, dpi in (("transient.png", 300), ("transient.pdf", None)):
        try:
            fig.savefig(out / name, dpi=dpi)
        except OSError as exc:
            raise _UsageError(f"--out {str(out)!r}: cannot write {name} ({exc.strerror})") from None


def _cmd_reproduce(args: argparse.Namespace) -> None:
    try:
        from .paper.run import reproduce
    except ImportError as exc:
        raise _UsageError(
            f"squeal reproduce needs the plots extra ({exc.name or exc} is missing): pip install 'squeal[plots]'"
        ) from None

    report = reproduce(args.out, samples=args.samples, workers=args.workers, progress=not args.no_progress)
    print(f"figures, data and report written to {report.parent} (see {report})")


def _cmd_calibrate(args: argparse.Namespace) -> None:
    from .paper.calibration import DEFAULT_FIT, calibrate

    params = _load_params(args)
    result = calibrate(params, fit=tuple(args.fit) if args.fit else DEFAULT_FIT)
    d = result.to_dict()
    if args.json:
        print(json.dumps(d))
        return
    print("fitted parameters:")
    for name, value in d["fitted"].items():
        print(f"  {name:28s} {value:.6g}")
    print("targets (spec section 8):")
    for t in d["targets"]:
        status = "ok  " if t["passed"] else "FAIL"
        lo, hi = t["acceptance"]
        print(f"  {status} {t['name']:44s} paper {t['paper']:<20} ours {t['value']:<10.5g} accept [{lo:.5g}, {hi:.5g}]")
    print(f"cost {d['cost']:.3g} after {d['evaluations']} evaluations")


def _cmd_uq(args: argparse.Namespace) -> None:
    from .uq import run_uq

    try:
        data = json.loads(args.spec.read_text(encoding="utf-8"))
    except OSError as exc:
        raise _UsageError(f"--spec {str(args.spec)!r}: cannot read it ({exc.strerror})") from None
    except (ValueError, UnicodeDecodeError) as exc:
        raise _UsageError(f"--spec {str(args.spec)!r}: not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise _UsageError(f"--spec {str(args.spec)!r}: expected a JSON object")
    result = run_uq(data, method=args.method, samples=args.samples, seed=args.seed, workers=args.workers)
    if args.out is not None:
        try:
            from .uq_report import write_report
        except ImportError as exc:
            raise _UsageError(
                f"squeal uq --out needs the plots extra ({exc.name or exc} is missing): pip install 'squeal[plots]'"
            ) from None
        try:
            write_report(args.out, result, data)
        except OSError as exc:
            raise _UsageError(f"--out {str(args.out)!r}: cannot write the report ({exc.strerror or exc})") from None
    d = result.to_dict()
    if args.json:
        print(json.dumps(d))
        return
    lo, hi = d["interval"]
    print(f"{d['method']}: P({d['quantity']}) = {d['probability']:.4g}, 95 % [{lo:.4g}, {hi:.4g}]")
    print(f"  {d['samples']} samples, {d['model_evaluations']} model runs, seed {d['seed']}")
    for kind in ("first", "total"):
        for name, v in d.get(kind, {}).items():
            print(f"  {kind:5s} {name:30s} {v['value']:+.4f}  [{v['low']:+.4f}, {v['high']:+.4f}]")
    if "cov" in d:
        print(f"  coefficient of variation {d['cov']:.3g} over {len(d['levels'])} levels")
    if "q2" in d:
        print(f"  surrogate Q2 (leave-one-out) {d['q2']:.4f}, surrogate probability {d['surrogate_probability']:.4g}")
    if args.out is not None:
        print(f"  report written to {args.out / 'report.md'}")


_COMMANDS: dict[str, Callable[[argparse.Namespace], None]] = {
    "uq": _cmd_uq,
    "analyse": _cmd_analyse,
    "sweep": _cmd_sweep,
    "study": _cmd_study,
    "field": _cmd_field,
    "sensitivity": _cmd_sensitivity,
    "transient": _cmd_transient,
    "reproduce": _cmd_reproduce,
    "calibrate": _cmd_calibrate,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``squeal`` command line; return the exit status."""
    parser = _build_parser()
    try:
        args = parser.parse_args(argv)
        args.handler(args)
    except _UsageError as exc:
        print(f"squeal: error: {exc}", file=sys.stderr)
        return 2
    except EquilibriumError as exc:
        print(f"squeal: error: {exc}", file=sys.stderr)
        return 1
    except SquealError as exc:
        print(f"squeal: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("squeal: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (``squeal sweep ... | head``): stop quietly, as other Unix tools do.
        # Python's recipe: point stdout at devnull so the interpreter's final flush cannot fail again.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
        return 141  # 128 + SIGPIPE, what a shell reports for a tool killed by SIGPIPE
    return 0


if __name__ == "__main__":
    sys.exit(main())
