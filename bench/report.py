"""The benchmark's plain-text report, from the figures it writes to ``bench.json``.

:func:`render` reads nothing but the figures, so the report can be redrawn from a
``bench.json`` of another run.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Final

from wide import summary

__all__ = ["render"]

Figures = Mapping[str, Any]
_SHOWN_STEPS: Final = 10  # columns of (b)'s per-step table
_LISTED_STEPS: Final = 3  # measured steps named before "..."
_MINUTES_FROM: Final = 600.0  # s: longer times get their minutes too

# The performance issue's targets, checked in :func:`_targets`.
STARTUP_X: Final = 3.0  # --help, --version, a missing file: at most this x import typer
FIT_X: Final = 60.0  # fit, whole process: at least this x the scikit-learn loop
EVALUATION_S: Final = 300.0  # the motor evaluation, 100 x 100, -j 2
FIT_PEAK_MIB: Final = 400.0  # fit of 10,000 demonstrations
APKM_MIB: Final = 16.0  # their apkm.json
BIC_SHARE: Final = 0.99  # BIC no worse than scikit-learn's, on each corpus


def render(figures: Figures) -> list[str]:
    """The report's lines: a header, the sections (a) to (h), the targets, the runtime."""
    lines = _header(figures)
    sections = (_a, _b, _c, _d, _e, _f, _g, _h, _i, _targets)
    for section in sections:
        lines += ["", *section(figures)]
    runtime = _s(figures["runtime_s"])
    return [*lines, "", f"runtime {runtime}; the figures are in {figures['output']} too"]


def _s(seconds: float) -> str:
    """Seconds to about three significant figures.

    >>> _s(0.6234), _s(23.84), _s(1670.2)
    ('0.62 s', '23.8 s', '1670 s (28 min)')
    """
    if seconds < 10:  # noqa: PLR2004 - three significant figures
        text = f"{seconds:.2f} s"
    elif seconds < 100:  # noqa: PLR2004
        text = f"{seconds:.1f} s"
    else:
        text = f"{seconds:.0f} s"
    return f"{text} ({seconds / 60:.0f} min)" if seconds >= _MINUTES_FROM else text


def _x(ratio: float) -> str:
    return f"{ratio:.0f}x" if ratio >= 10 else f"{ratio:.1f}x"  # noqa: PLR2004


def _pct(share: float) -> str:
    return f"{100 * share:.1f} %"


def _bar(met: bool) -> str:
    return "met" if met else "MISSED"


def _header(figures: Figures) -> list[str]:
    m = figures["machine"]
    load = ", ".join(f"{v:.1f} {k}" for k, v in m["load_average"].items())
    return [
        f"ttm-pipe benchmark: every figure below comes from `{figures['command']}`",
        (
            f"machine: {m['cores']} cores ({m['cores_usable']} usable), other work shares them: "
            f"load average (1 min) as each section starts {load}; Python {m['python']}, numpy "
            f"{m['numpy']}, scikit-learn {m['scikit-learn']}, ttm-pipe {m['ttm-pipe']} at "
            f"{m['revision']}; {m['date']}"
        ),
        "timings: wall time in this process, one BLAS/OpenMP thread (threadpool_limits(1))",
    ]


def _a(figures: Figures) -> list[str]:
    a = figures["a"]
    ours, theirs, ratio, target = a["batched"], a["sklearn"], a["ratio"], a["target_ratio"]
    runs = " ".join(f"{x:.2f}" for x in ours["runs_fit_s"])
    return [
        (
            f"(a) fit {a['dataset']} ({a['demos']} demonstrations, {a['pairs']} pairs = "
            f"{a['sets']} sets): batched {_s(ours['fit_s'])}, scikit-learn {_s(theirs['fit_s'])}, "
            f"ratio {_x(ratio)} (target >= {target:.0f}x: {_bar(ratio >= target)})"
        ),
        (
            f"    the fitter calls alone; batched: median of {len(ours['runs_fit_s'])} runs "
            f"({runs} s), scikit-learn: 1 run"
        ),
        (
            f"    fit_apkm end to end: batched {_s(ours['fit_apkm_s'])} "
            f"(CPU {_s(ours['cpu_s'])}), scikit-learn {_s(theirs['fit_apkm_s'])} "
            f"(CPU {_s(theirs['cpu_s'])}), ratio "
            f"{_x(a['ratio_fit_apkm'])}; of it keypoint differences {_s(a['differences_s'])}"
        ),
    ]


def _split(run: Figures) -> str:
    p = run["parts_s"]
    return (
        f"fit {_s(p['fit'])}, degrees {_s(p['degrees'])}, STTC assignment {_s(p['assign'])}, "
        f"subtasks + scoring {_s(p['subtasks_scoring'])}, other {_s(p['other'])}"
    )


def _how_measured(b: Figures) -> str:
    sampled: Sequence[int] = b["sampled_steps"]
    if len(sampled) == b["steps"]:
        return f"measured at all {b['steps']} steps"
    listed = [*sampled[:_LISTED_STEPS], "...", sampled[-1]]
    if len(sampled) <= _LISTED_STEPS + 1:
        listed = list(sampled)
    return (
        f"extrapolated from {len(sampled)} of {b['steps']} steps "
        f"({', '.join(map(str, listed))}: their sum x {b['steps'] / len(sampled):g}; "
        f"`{b['full_command']}` measures every step)"
    )


def _per_step(b: Figures) -> list[str]:
    """Seconds per step of ours and the reference, at (up to 10 of) the measured steps."""
    sampled: Sequence[int] = b["sampled_steps"]
    every = max(1, len(sampled) // _SHOWN_STEPS)
    shown = sampled[every - 1 :: every]
    ours = {s["step"]: s for s in b["ours"]["per_step_s"]}
    ref = {s["step"]: s for s in b["reference"]["per_step_s"]}
    rows = [
        ("step", [f"{t:>7}" for t in shown]),
        ("ours (s)", [f"{ours[t]['total']:7.3f}" for t in shown]),
        ("  of it fit", [f"{ours[t]['fit']:7.3f}" for t in shown]),
        ("scikit-learn (s)", [f"{ref[t]['total']:7.2f}" for t in shown]),
        ("  of it fit", [f"{ref[t]['fit']:7.2f}" for t in shown]),
    ]
    return [f"      {name:18}" + " ".join(cells) for name, cells in rows]


def _scores(b: Figures) -> str:
    final = ", ".join(
        f"{m} P {v['precision']:.3f} R {v['recall']:.3f} "
        + ("correct" if v["correct_scenario"] else "wrong")
        for m, v in b["ours"]["final_scores"].items()
    )
    return (
        "    same apkm precision, recall and verdict as scikit-learn at "
        f"{b['same_apkm_scores_at_sampled_steps']} of {len(b['sampled_steps'])} measured steps; "
        f"ours at step {b['steps']}: {final}"
    )


def _plans(plans: Mapping[str, int]) -> str:
    total = sum(plans.values()) or 1
    names = ("warm", "cold + warm", "cold", "one value")
    return ", ".join(f"{name} {_pct(plans.get(name, 0) / total)}" for name in names)


def _b(figures: Figures) -> list[str]:
    b = figures["b"]
    ours, ref, cold = b["ours"], b["reference"], b["cold"]
    shares = ", ".join(
        f"{name} {_pct(v['mean'])} (max {_pct(v['max'])}, {v['steps']} steps)"
        for name, v in b["unchanged_sets"].items()
    )
    return [
        (
            f"(b) learning scenario {b['scenario']} of {b['dataset']} (seed {b['seed']}): "
            f"{b['steps']} demonstrations added one by one, after each fit + infer + score "
            "(apkm and symbolic methods)"
        ),
        f"    ours (batched, warm starts)   {_s(ours['total_s'])}: {_split(ours)}",
        f"    scikit-learn (cold, fit_each) {_s(ref['extrapolated_total_s'])}, {_how_measured(b)}",
        f"    ratio {_x(b['ratio'])}",
        (
            f"    at the measured steps alone: ours {_s(b['ours_at_sampled_steps_s'])}, "
            f"scikit-learn {_s(ref['total_s'])} ({_split(ref)}), "
            f"ratio {_x(b['ratio_at_sampled_steps'])}"
        ),
        *_per_step(b),
        _scores(b),
        "  what the learner reuses (issue item 3):",
        (
            f"    warm starts: warm {_s(ours['total_s'])} (fit {_s(ours['parts_s']['fit'])}), "
            f"cold batched every step {_s(cold['total_s'])} (fit {_s(cold['parts_s']['fit'])}): "
            f"{_x(b['warm_vs_cold_ratio'])} (fit {_x(b['warm_vs_cold_fit_ratio'])})"
        ),
        f"      how the warm run fitted the sets it refitted: {_plans(ours['plans'])}",
        f"    unchanged pairs kept: share of sets with no new points per step, mean {shares}",
        (
            f"    differences once: prepare {_s(b['prepare_s'])} for all {b['dataset']} "
            f"demonstrations, against {_s(b['differences_every_step_s'])} for "
            "keypoint_differences of the demonstrations seen, recomputed at each of the "
            f"{b['steps']} steps"
        ),
    ]


def _against(share: float, bar: float) -> str:
    return f"{_pct(share)} (bar >= {100 * bar:.0f} %: {_bar(share >= bar)})"


def _quality(figures: Figures, bars: Figures) -> str:
    mean, most = figures["mean_bic_difference"], bars["mean_bic_difference"]
    line = (
        f"BIC no worse on {_against(figures['bic_no_worse'], bars['bic_no_worse'])}, "
        f"mean BIC difference {mean:+.3f} (bar <= {most:g}: {_bar(mean <= most)})"
    )
    if figures["degrees_close"] is not None:
        close = _against(figures["degrees_close"], bars["degrees_close"])
        line += f", Allen degrees within {bars['degree_gap']} on {close} of pairs"
    return line


def _source(source: str, figures: Figures) -> str:
    line = (
        f"{source:17} {figures['sets']:5} sets: no worse {_pct(figures['bic_no_worse'])}, "
        f"mean difference {figures['mean_bic_difference']:+.3f}"
    )
    if figures["degrees_close"] is not None:
        line += f", degrees close on {_pct(figures['degrees_close'])} of {figures['pairs']} pairs"
    return line


def _c(figures: Figures) -> list[str]:
    c, bars = figures["c"], figures["c"]["bars"]
    corpus, warm = c["corpus"], c["warm"]
    draws = "; ".join(f"{name} n = {', '.join(map(str, n))}" for name, n in c["draws"].items())
    return [
        (
            "(c) quality: batched against scikit-learn (fit_mixture): the BIC of each set, the "
            "13 fuzzy Allen degrees of each pair"
        ),
        (
            f"    corpus: all pairs' sets of the first n demonstrations ({draws}) and "
            f"{c['random_sets']} seeded random multimodal sets: {corpus['sets']} sets, "
            f"{corpus['pairs']} pairs"
        ),
        f"      {_quality(corpus, bars)}",
        *(f"      {_source(source, f)}" for source, f in c["by_source"].items()),
        (
            f"    human-like labels (noisy benchmarks, stirring's occurrences; n = "
            f"{', '.join(map(str, c['labelled_draws']))}): {c['labelled']['sets']} sets, "
            f"{c['labelled']['pairs']} pairs"
        ),
        f"      {_quality(c['labelled'], bars)}",
        (
            f"    warm-started fits of (b) at its {len(warm['steps'])} measured steps: "
            f"{warm['sets']} sets, {warm['pairs']} pairs"
        ),
        f"      {_quality(warm, bars)}",
    ]


def _d(figures: Figures) -> list[str]:
    d = figures["d"]
    return [
        (
            f"(d) peak memory (ru_maxrss): this process {d['self_kib'] / 1024:.0f} MiB; "
            f"its largest child {d['children_kib'] / 1024:.0f} MiB (the stages of (e) "
            "list their own)"
        ),
        (
            "    the scikit-learn workers of (c) themselves (VmHWM): "
            f"{d['worker_kib'] / 1024:.0f} MiB at most"
        ),
    ]


def _e(figures: Figures) -> list[str]:
    e = figures["e"]
    lines = [
        (
            f"(e) {e['demos']} synthetic motor disassembly demonstrations (one MCAP file "
            f"each): synth {_s(e['synth']['seconds'])}, "
            f"{e['synth']['peak_kib'] / 1024:.0f} MiB"
        ),
    ]
    for run in e["runs"]:
        stages = ", ".join(
            f"{name} {_s(f['seconds'])} / {f['peak_kib'] / 1024:.0f} MiB"
            for name, f in run["stages"].items()
        )
        lines.append(f"    fit --jobs {run['fit_jobs']}: {stages} (time / peak memory)")
    sizes = e["runs"][0]["bytes"]
    lines.append(
        "    artefacts: "
        + ", ".join(f"{name} {size / 2**20:.1f} MiB" for name, size in sizes.items())
    )
    same = "identical" if e["identical"] else "DIFFERENT"
    lines.append(f"    the two runs' artefacts (sha256): {same}")
    return lines


def _f(figures: Figures) -> list[str]:
    f = figures["f"]
    median, typer_s = f["median_s"], f["median_s"]["import typer"]
    shown = ", ".join(
        f"{name} {_s(median[name])} ({_x(f['vs_import_typer'][name])}, "
        f"{_x(f['vs_typer_app'][name])} the typer app)"
        for name in f["vs_import_typer"]
    )
    return [
        (
            f"(f) start-up, whole process, median of {f['rounds']} rounds: "
            f'python -c "import typer" {_s(typer_s)}; a typer app of one command, '
            f"missing file {_s(median['typer app, missing file'])} "
            f"({_x(f['floor_vs_import_typer'])})"
        ),
        f"    ttm-pipe: {shown}",
    ]


def _g(figures: Figures) -> list[str]:
    g = figures["g"]
    return [
        (
            f"(g) ttm-pipe fit, whole process, the first {g['demos']} motor demonstrations "
            f"({g['actions']} actions), one process, one BLAS thread: batched "
            f"{_s(g['batched_s'])} (median of {len(g['batched_runs_s'])}), --fitter sklearn "
            f"{_s(g['sklearn_s'])}: {_x(g['ratio'])}"
        ),
        *([_floor(g)] if "floor_s" in g else []),
    ]


def _floor(g: Figures) -> str:
    lines = [
        (
            f"    floor: a process that imports typer, numpy and pyarrow and reads the table "
            f"takes {_s(g['floor_s'])}, so no fit here could beat {_x(g['ceiling_ratio'])}"
        )
    ]
    if "nothing_to_fit_s" in g:
        lines.append(
            f"    the first demonstration alone (the same sets, one value each: nothing to "
            f"fit) takes {_s(g['nothing_to_fit_s'])}: a fitter that took no time, with the "
            f"rest of fit as it is, would reach {_x(g['nothing_to_fit_ratio'])}"
        )
    if "compiled_fit_s" in g:
        lines.append(
            f"    the compiled kernels, once loaded, fit these sets in "
            f"{_s(g['compiled_fit_s'])} in process: with the rest of fit, "
            f"{_x(g['compiled_ratio'])}"
        )
    return "\n".join(lines)


def _h(figures: Figures) -> list[str]:
    h = figures["h"]
    warm = ", ".join(f"{m} {n}" for m, n in sorted(h["correct_at_last_step"].items()))
    cold = ", ".join(f"{m} {n}" for m, n in sorted(h["cold_correct_at_last_step"].items()))
    # Per scenario, --cold against the warm run: a ratio within one run, which the
    # machine's speed on the day (seen to vary by half) leaves alone.
    per_cold = h["cold_seconds"] / h["cold_scenarios"]
    per_warm = h["seconds"] / h["scenarios"]
    return [
        (
            f"(h) ttm-pipe evaluate motor_disassembly, {h['scenarios']} scenarios x "
            f"{h['demos']} demonstrations, both methods, -j {h['jobs']}: "
            f"{_s(h['seconds'])}, peak {h['peak_kib'] / 1024:.0f} MiB (main process)"
        ),
        (
            f"    its first {h['cold_scenarios']} scenarios with --cold: "
            f"{_s(h['cold_seconds'])} ({_x(per_cold / per_warm)} the warm run's time a "
            f"scenario); mean precision and recall of every step differ by at "
            f"most {h['largest_precision_gap']:.4f} and {h['largest_recall_gap']:.4f} "
            f"(bar {h['bar']}); correct at the last step: warm {warm}, cold {cold}"
        ),
    ]


def _i(figures: Figures) -> list[str]:
    first, *rest = summary(figures["i"])
    return [f"(i) {first}", *(f"  {line}" for line in rest)]


def _targets(figures: Figures) -> list[str]:
    """The performance issue's targets, each against this run's figure."""
    f, g, h, e, i = (figures[k] for k in "fghei")
    startup = max(f["vs_import_typer"][n] for n in ("--version", "--help", "fit, missing file"))
    tables = h["correct_at_last_step"] == h["cold_correct_at_last_step"] and (
        max(h["largest_precision_gap"], h["largest_recall_gap"]) <= h["bar"]
    )
    fit_peak = max(r["stages"]["fit"]["peak_kib"] for r in e["runs"]) / 1024
    size = e["runs"][0]["bytes"]["apkm.json"] / 2**20
    corpus = figures["c"]["corpus"]["bic_no_worse"]
    labelled = figures["c"]["labelled"]["bic_no_worse"]
    rows = [
        ("--help, --version, missing file vs import typer", _x(startup), f"<= {STARTUP_X:g}x",
         startup <= STARTUP_X),
        ("fit, whole process, vs the scikit-learn loop", _x(g["ratio"]), f">= {FIT_X:g}x",
         g["ratio"] >= FIT_X),
        *([("  the most any fit could reach (floor of (g))", _x(g["ceiling_ratio"]),
            f">= {FIT_X:g}x", g["ceiling_ratio"] >= FIT_X)] if "ceiling_ratio" in g else []),
        *([("  a fitter taking no time, the rest of fit as it is", _x(g["nothing_to_fit_ratio"]),
            f">= {FIT_X:g}x", g["nothing_to_fit_ratio"] >= FIT_X)]
          if "nothing_to_fit_ratio" in g else []),
        *([("  the compiled kernels, loaded, the rest of fit as it is", _x(g["compiled_ratio"]),
            f">= {FIT_X:g}x", g["compiled_ratio"] >= FIT_X)] if "compiled_ratio" in g else []),
        (f"evaluate, {h['scenarios']} x {h['demos']}, -j {h['jobs']}", _s(h["seconds"]),
         f"<= {EVALUATION_S:g} s", h["seconds"] <= EVALUATION_S),
        ("  its tables against --cold", "same" if tables else "DIFFERENT",
         f"within {h['bar']}", tables),
        (f"fit of {e['demos']} demonstrations: peak memory", f"{fit_peak:.0f} MiB",
         f"<= {FIT_PEAK_MIB:g} MiB", fit_peak <= FIT_PEAK_MIB),
        (f"  apkm.json of {e['demos']} demonstrations", f"{size:.1f} MiB",
         f"<= {APKM_MIB:g} MiB", size <= APKM_MIB),
        (f"{i['actions']} actions, {i['demos']} demonstrations: fit + infer",
         _s(i["fit_plus_infer_s"]), f"<= {i['target_s']:g} s", i["within_target"]),
        ("BIC no worse than scikit-learn, quality corpus", _pct(corpus),
         f">= {100 * BIC_SHARE:g} %", corpus >= BIC_SHARE),
        ("  the same on human-like labels", _pct(labelled), f">= {100 * BIC_SHARE:g} %",
         labelled >= BIC_SHARE),
    ]  # fmt: skip
    width = max(len(r[0]) for r in rows)
    lines = ["targets of the performance issue, from this run:"]
    for name, value, target, met in rows:
        lines.append(f"    {name:{width}}  {value:>12}  {target:>10}  {_bar(met)}")
    return lines
