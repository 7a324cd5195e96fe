"""Reproduce the paper: figures 2–10 (spec section 9), their data and a report of the targets.

:func:`reproduce` is the orchestration: it runs the campaign
(:mod:`~squeal_model.paper.campaign`: about 330 Monte-Carlo study points, a friction
sweep and a few single-sample pressure maps), evaluates the targets of spec section 8
on the same results (:mod:`~squeal_model.paper.targets`), and writes the figures
(:mod:`~squeal_model.paper.figures`), the CSV data behind them
(:mod:`~squeal_model.paper.tables`) and ``report.md``
(:mod:`~squeal_model.paper.report`). Like :mod:`squeal_model.cli` it is an edge of
the core: it writes files, but prints nothing except the optional progress bar on
stderr. It needs the ``plots`` extra (matplotlib, tqdm).
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import time
from collections.abc import Callable
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any, cast

import numpy as np
from matplotlib.figure import Figure

from ..errors import OutputError
from ..modes import DEFAULT_INSTABILITY_TOLERANCE
from ..params import ModelParams, make_params
from . import figures
from .campaign import (
    DEFAULT_SEED,
    FIG4_SIGMAS_MPA,
    FIG6_SIGMAS_MPA,
    FIG9_PATCHES_MM,
    SIGMA_SWEEP_PATCH_MM,
    StudyCache,
    campaign_keys,
    figure3_sweep,
    homogeneous_analysis,
    homogeneous_sweep,
    patch_sweep_keys,
    pressure_map,
    sigma_sweep_keys,
)
from .figures import FIGURES, PressureMap, print_style, save_figure
from .report import report_text
from .tables import (
    FIG7_COLUMNS,
    LOCK_IN_COLUMNS,
    STUDY_COLUMNS,
    SWEEP_COLUMNS,
    fig7_rows,
    lock_in_rows,
    study_rows,
    sweep_rows,
    write_csv,
    write_map_csv,
)
from .targets import all_targets

__all__ = ["reproduce"]

#: A figure written: its number, what it shows, the files (figure and data).
_Written = tuple[int, str, list[str]]


def _output_error(exc: OSError, out_dir: Path) -> OutputError:
    where = exc.filename if exc.filename is not None else out_dir
    return OutputError(f"cannot write {str(where)!r}: {exc.strerror or exc}")


def _claim(jobs: list[Callable[[], _Written]], counter: Any) -> list[_Written]:
    """Run jobs in order of the shared counter until none is left (``counter=None``: all of them)."""
    if counter is None:
        return [job() for job in jobs]
    done: list[_Written] = []
    while True:
        with counter.get_lock():
            i = counter.value
            counter.value += 1
        if i >= len(jobs):
            return done
        done.append(jobs[i]())


def _child(jobs: list[Callable[[], _Written]], counter: Any, out_dir: Path, send: Connection) -> None:
    try:
        result: tuple[str, object] = ("ok", _claim(jobs, counter))
    except OSError as exc:
        result = ("output", str(_output_error(exc, out_dir)))
    except BaseException as exc:  # reported to the parent, which raises it
        result = ("error", f"{type(exc).__name__}: {exc}")
    send.send(result)
    send.close()


def _draw_all(jobs: list[Callable[[], _Written]], out_dir: Path) -> list[_Written]:
    """Run the figure jobs in this process and a forked one (POSIX), each taking the next job when free.

    The jobs are closures over the campaign's results: the forked child inherits them, so
    nothing is pickled but the list of files each job wrote. Where fork is missing the jobs
    run here, one after the other. Raises OutputError as the jobs would in this process.
    """
    if "fork" not in multiprocessing.get_all_start_methods() or len(jobs) < 2:
        try:
            return _claim(jobs, None)
        except OSError as exc:
            raise _output_error(exc, out_dir) from None
    ctx = multiprocessing.get_context("fork")
    counter = ctx.Value("i", 0)
    receive, send = ctx.Pipe(duplex=False)
    process = ctx.Process(target=_child, args=(jobs, counter, out_dir, send), daemon=True)
    process.start()
    send.close()
    try:
        here = _claim(jobs, counter)
    except BaseException as exc:
        process.terminate()
        process.join()
        receive.close()
        if isinstance(exc, OSError):
            raise _output_error(exc, out_dir) from None
        raise
    try:
        status, payload = receive.recv()
    except EOFError:
        status, payload = "error", "the figure process ended without a result"
    finally:
        process.join()
        receive.close()
    if status == "output":
        raise OutputError(str(payload))
    if status != "ok":
        raise RuntimeError(f"drawing the figures failed: {payload} (exit code {process.exitcode})")
    return here + cast(list[_Written], payload)


def reproduce(
    out: str | os.PathLike[str],
    *,
    samples: int = 1000,
    workers: int = 1,
    progress: bool = True,
    params: ModelParams | None = None,
    seed: int = DEFAULT_SEED,
    tolerance: float = DEFAULT_INSTABILITY_TOLERANCE,
) -> Path:
    """Make figures 2–10 of the paper with their data and a report of the section-8 targets.

    Parameters
    ----------
    out
        Output directory (created if needed; existing files of the same names are replaced).
    samples
        Samples per Monte-Carlo study point (the paper: 1000).
    workers
        Processes over which the study points are spread; does not change any result.
    progress
        Show a progress bar over the study points on stderr.
    params
        Model parameters; the ``paper`` preset when ``None``.
    seed
        Seed of every study point and first seed of the pressure maps.
    tolerance
        Instability tolerance of spec section 4.

    Returns
    -------
    pathlib.Path
        ``out / "report.md"``.

    Raises
    ------
    InvalidParameterError
        A bad argument.
    OutputError
        The output directory cannot be created or a file cannot be written.
    """
    t_start = time.perf_counter()
    cpu0 = os.times()
    cpu_start = cpu0.user + cpu0.system + cpu0.children_user + cpu0.children_system
    preset = "paper" if params is None else None
    params = make_params("paper") if params is None else params
    out_dir = Path(out)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the output directory {str(out_dir)!r}: {exc.strerror or exc}") from None
    if not os.access(out_dir, os.W_OK):
        raise OutputError(f"the output directory {str(out_dir)!r} is not writable")
    cache = StudyCache(params, samples=samples, seed=seed, tolerance=tolerance, workers=workers)
    timing: dict[str, float] = {}

    t = time.perf_counter()
    reference = homogeneous_analysis(params)
    sweep_result = homogeneous_sweep(params)
    timing["homogeneous analysis and sweep"] = time.perf_counter() - t

    def figure(n: int, build: Callable[[], Figure], *data: str) -> _Written:
        with print_style():
            written = save_figure(build(), out_dir / f"fig{n}")
        return (n, FIGURES[n], [*(w.name for w in written), *data])

    def fig2() -> _Written:
        map2 = PressureMap("homogeneous", 0.0, 0.0, reference)
        write_map_csv(out_dir / "fig2_pressure.csv", params, map2)
        return figure(2, lambda: figures.fig2(params, map2), "fig2_pressure.csv")

    def fig3() -> _Written:
        write_csv(out_dir / "fig3_modes.csv", SWEEP_COLUMNS, sweep_rows(sweep_result))
        write_csv(out_dir / "fig3_lock_in.csv", LOCK_IN_COLUMNS, lock_in_rows(sweep_result))
        detailed = figure3_sweep(params, sweep_result)
        return figure(3, lambda: figures.fig3(detailed), "fig3_modes.csv", "fig3_lock_in.csv")

    def fig4() -> _Written:
        e_mpa, pdf = figures.fig4_data(params)
        write_csv(
            out_dir / "fig4_density.csv",
            ("e_mpa", *(f"pdf_sigma_{s:g}mpa_per_mpa" for s in FIG4_SIGMAS_MPA)),
            np.column_stack([e_mpa, pdf]).tolist(),
        )
        return figure(4, lambda: figures.fig4(e_mpa, pdf), "fig4_density.csv")

    def fig5() -> _Written:
        write_csv(out_dir / "fig5_unstable_vs_sigma.csv", STUDY_COLUMNS, study_rows(cache, sigma_sweep_keys()))
        return figure(5, lambda: figures.fig5(cache), "fig5_unstable_vs_sigma.csv")

    def fig6() -> _Written:
        maps6 = [
            PressureMap(f"σ = {s:g} MPa", s, SIGMA_SWEEP_PATCH_MM, pressure_map(params, s, SIGMA_SWEEP_PATCH_MM, seed))
            for s in FIG6_SIGMAS_MPA
        ]
        names6 = [f"fig6_pressure_sigma_{m.sigma_mpa:g}mpa.csv" for m in maps6]
        for m, name in zip(maps6, names6, strict=True):
            write_map_csv(out_dir / name, params, m)
        return figure(6, lambda: figures.fig6_9(params, maps6, "Fig. 6 — pressure for several σ, µ = 0.3"), *names6)

    def fig7() -> _Written:
        write_csv(out_dir / "fig7_frequencies.csv", FIG7_COLUMNS, fig7_rows(cache))
        return figure(7, lambda: figures.fig7(cache, reference), "fig7_frequencies.csv")

    def fig8() -> _Written:
        write_csv(out_dir / "fig8_unstable_vs_patch.csv", STUDY_COLUMNS, study_rows(cache, patch_sweep_keys(0.3)))
        return figure(8, lambda: figures.fig8(cache), "fig8_unstable_vs_patch.csv")

    def fig9() -> _Written:
        maps9 = [
            PressureMap(f"patch {p:g} mm", 1000.0, p, pressure_map(params, 1000.0, p, seed)) for p in FIG9_PATCHES_MM
        ]
        names9 = [f"fig9_pressure_patch_{m.patch_mm:g}mm.csv" for m in maps9]
        for m, name in zip(maps9, names9, strict=True):
            write_map_csv(out_dir / name, params, m)
        title9 = "Fig. 9 — pressure for several patch sizes, σ = 1000 MPa, µ = 0.3"
        return figure(9, lambda: figures.fig6_9(params, maps9, title9), *names9)

    def fig10() -> _Written:
        write_csv(
            out_dir / "fig10_unstable_vs_patch.csv",
            STUDY_COLUMNS,
            study_rows(cache, patch_sweep_keys(0.2) + patch_sweep_keys(0.6)),
        )
        return figure(10, lambda: figures.fig10(cache), "fig10_unstable_vs_patch.csv")

    t = time.perf_counter()
    keys = campaign_keys()
    from tqdm import tqdm

    with tqdm(
        total=len(keys), desc="study points", unit="point", file=sys.stderr, leave=False, disable=not progress
    ) as bar:

        def advance(done: int, total: int) -> None:
            bar.update(done - bar.n)

        cache.compute(keys, progress=advance)
    timing[f"Monte-Carlo studies ({len(cache)} points x {samples} samples)"] = time.perf_counter() - t

    t = time.perf_counter()
    targets = all_targets(params, studies=cache, analysis=reference, sweep_result=sweep_result, seed=seed)
    timing["targets (reusing the studies; 35 more pressure maps)"] = time.perf_counter() - t

    # two processes take the figures one at a time, the costliest first (PNG and PDF each)
    t = time.perf_counter()
    files = _draw_all([fig7, fig9, fig6, fig10, fig8, fig4, fig5, fig2, fig3], out_dir)
    files.sort()
    timing["figures and CSV files (two processes; PNG and PDF)"] = time.perf_counter() - t
    timing["total"] = time.perf_counter() - t_start
    cpu = os.times()
    timing["CPU time (user + system, with workers)"] = (
        cpu.user + cpu.system + cpu.children_user + cpu.children_system - cpu_start
    )
    report = out_dir / "report.md"
    text = report_text(
        params=params,
        preset=preset,
        cache=cache,
        targets=targets,
        timing=timing,
        files=files,
        sweep_result=sweep_result,
    )
    try:
        report.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise _output_error(exc, out_dir) from None
    return report
