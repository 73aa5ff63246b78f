"""REPORT_DIR/report.md (mean ± std tables, PNG figures, plain verdicts) and results.json."""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from psg.metrics.nrmse import MIN_SIGNAL_TO_NOISE

from .data import Prepared


def _pm(cell: dict[str, Any]) -> str:
    return f"{cell['mean']:.2f} ± {cell['std']:.2f}"


NOISE_MARK = "⚠"  # next to a number whose ground truth is essentially noise


def _md_table(
    table: dict[str, dict[str, Any]], groups: list[str], truth: dict[str, dict[str, Any]] | None = None
) -> list[str]:
    """Mean ± std per condition and target group; a group whose ground truth is noise gets NOISE_MARK."""
    mark = {g: f" {NOISE_MARK}" if truth and not truth[g]["meaningful"] else "" for g in groups}
    lines = [
        "| condition | " + " | ".join(f"{g} NRMSE % (mean ± std)" for g in groups) + " |",
        "|---|" + "---|" * len(groups),
    ]
    for cond, row in table.items():
        lines.append(f"| {cond} | " + " | ".join(_pm(row[g]) + mark[g] for g in groups) + " |")
    return lines


def _truth_lines(truth: dict[str, dict[str, Any]], units: dict[str, str]) -> list[str]:
    """What the test ground truth of each group allows NRMSE to say (see psg.metrics.nrmse.truth_quality)."""
    lines = []
    for g, q in truth.items():
        u = f" {units[g]}" if units.get(g) else ""
        text = (
            f"- ground truth of `{g}`: range {q['range']:.3g}{u}, signal std {q['signal_std']:.3g}{u}, "
            f"noise std {q['noise_std']:.3g}{u}, signal/noise {q['signal_to_noise']:.2f}; a perfect noise-free "
            f"prediction would score {q['floor_nrmse']:.2f} %, the best constant {q['constant_nrmse']:.2f} %."
        )
        if not q["meaningful"]:
            text += (
                f" **{NOISE_MARK} essentially noise (signal/noise < {MIN_SIGNAL_TO_NOISE:g}): NRMSE of `{g}` "
                "here measures the sensor's noise and drift, not the model, and is not meaningful.**"
            )
        lines.append(text)
    return lines


def _comparison_lines(
    comparisons: list[dict[str, Any]], truth: dict[str, dict[str, Any]] | None = None, suffix: str = ""
) -> list[str]:
    """One line per paired comparison: the mean difference (a − b, NRMSE points; negative = a better), its 95 %
    t-interval over seeds and the verdict read from it. A group whose ground truth is noise gets no verdict."""
    lines = []
    for c in comparisons:
        g = c["group"]
        what = f"{c['a']} vs {c['b']}" + (" (the best augmentation here)" if c.get("best_augmentation") else "")
        if truth and not truth[g]["meaningful"]:
            lines.append(
                f"- no verdict {c['a']} vs {c['b']} on {g}: its ground truth is essentially noise "
                f"({NOISE_MARK}){suffix}."
            )
            continue
        ci = c["ci95"]
        interval = f"95 % CI [{ci[0]:+.2f}, {ci[1]:+.2f}]" if ci else "no interval (one seed)"
        word = {"better": f"**{c['a']} is better**", "worse": f"**{c['a']} is worse**"}.get(
            c["verdict"], f"{c['a']}: no difference shown"
        )
        lines.append(
            f"- {what} on {g}: {word}; paired difference {c['diff_mean']:+.2f} points, {interval} "
            f"over {c['n']} seeds{suffix}."
        )
    return lines


def _windows_lines(w: dict[str, Any]) -> list[str]:
    masked = ", ".join(f"`{g}` {100 * f:.1f} %" for g, f in w["targets_masked_fraction"].items())
    by_input = ", ".join(f"{k} {v}" for k, v in sorted(w["dropped_by_input"].items())) or "none"
    return [
        f"- windows: {w['used']} used ({100 * w['used_fraction']:.1f} %; {w['used_by_split']['train']} training, "
        f"{w['used_by_split']['val']} validation, {w['used_by_split']['test']} test), "
        f"{w['dropped_missing_input']} dropped for a missing input (by input: {by_input}); target values "
        f"masked (not observed, left out of loss and NRMSE): {masked}; "
        f"{w['windows_with_a_masked_target']} used windows hold at least one masked target."
    ]


def _steps_note(cfg: Any) -> str:
    inf = cfg.inference
    protocol = (
        f"AdamW, peak lr {inf.lr:g}, {inf.schedule} schedule after {inf.warmup_epochs:g} warm-up epochs, "
        + (f"gradient norm clipped at {inf.grad_clip:g}" if inf.grad_clip > 0 else "no gradient clipping")
        + f", early stopping (patience {inf.patience}) on the shared "
        "real validation windows with the best weights restored"
    )
    if inf.batches_per_epoch:
        return (
            f"Every training set gets the same optimiser steps: {inf.batches_per_epoch} mini-batches of "
            f"{inf.batch_size} windows per epoch, at most {inf.max_epochs} epochs; sets differ only in how many "
            f"distinct windows those steps see. {protocol}."
        )
    return (
        f"{protocol}. Each training stops early or at the epoch limit; a set twice as large also gets twice "
        "the gradient steps per epoch. Mixed and the Half + augmentation sets have the same size, so those rows "
        "are the like-for-like comparison; Half has half the steps per epoch."
    )


def _group_units(p: Prepared) -> dict[str, str]:
    """A target group's unit when all its features share one (else empty)."""
    out = {}
    for g, cols in p.target_cols.items():
        us = {p.units.get(p.feature_names[c], "") for c in cols}
        out[g] = us.pop() if len(us) == 1 else ""
    return out


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _trace(p: Prepared, cols: list[int]) -> np.ndarray:
    """Indices, in time order, of the test windows of the episode where ``cols`` move most
    (a force plot of free bending would show only sensor noise, a marker plot of tip contact nothing)."""
    last = p.test.x[:, -1][:, cols]  # (n, len(cols)) last step of each window
    episodes = np.unique(p.test.episode)
    spread = [
        np.nansum(np.nanvar(last[p.test.episode == ep], axis=0)) if (p.test.episode == ep).sum() > 1 else -1.0
        for ep in episodes
    ]
    ep = episodes[int(np.argmax(spread))]
    idx = np.flatnonzero(p.test.episode == ep)
    return idx[np.argsort(p.test.start[idx])]


def _per_step(p: Prepared, idx: np.ndarray, values: np.ndarray, skip: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Episode steps covered by the windows ``idx`` and, per step, ``values`` (n_test, T, F) taken from the
    earliest window covering it (the one with the most context before it), leaving out the first ``skip``
    steps of every window. Returns (steps, (len, F))."""
    T = p.test.x.shape[1]
    first, last = int(p.test.start[idx].min()), int(p.test.start[idx].max()) + T
    out = np.full((last - first, values.shape[2]), np.nan)
    covered = np.zeros(last - first, dtype=bool)  # by a window (a value in it may still be NaN: not observed)
    for i in idx[::-1]:  # later windows first, so an earlier one overwrites the steps they share
        k = int(p.test.start[i]) - first
        out[k + skip : k + T] = values[i, skip:]
        covered[k + skip : k + T] = True
    return np.arange(first, last)[covered], out[covered]


def _stretch(steps: np.ndarray, span: int) -> np.ndarray:
    """Mask of the ``span``-step stretch holding the most covered steps (a readable zoom)."""
    if len(steps) == 0 or steps[-1] - steps[0] < span:
        return np.ones(len(steps), dtype=bool)
    counts = np.searchsorted(steps, steps + span) - np.arange(len(steps))
    s0 = steps[int(np.argmax(counts))]
    return (steps >= s0) & (steps < s0 + span)


def _broken(t: np.ndarray, *ys: np.ndarray, step: float) -> tuple[np.ndarray, ...]:
    """``t`` and ``ys`` with a NaN at each gap longer than one ``step`` (no window covers it: a value was
    missing), so lines do not bridge a gap."""
    gaps = np.flatnonzero(np.diff(t) > 1.5 * step) + 1
    return tuple(np.insert(np.asarray(v, dtype=np.float64), gaps, np.nan, axis=0) for v in (t, *ys))


def _where(p: Prepared, idx: np.ndarray) -> str:
    return f"test windows of `{p.test.scenario[idx[0]]}` (episode {p.test.episode[idx[0]]}), Overall models, run 1"


ZOOM_S = 120.0  # seconds shown of the estimation and error traces


def figures_a(p: Prepared, examples: dict[str, np.ndarray], fig_dir: Path) -> dict[str, str]:
    """Force vs ground truth over time, marker trajectory, error over time with the worst points.
    Each step's value comes from the test window that covers it with the most context."""
    plt = _plt()
    fig_dir.mkdir(parents=True, exist_ok=True)
    names = list(p.target_cols)
    out: dict[str, str] = {}
    dt = 1.0 / p.fps
    first = p.target_cols[names[0]]
    idx = _trace(p, first)
    steps, truth = _per_step(p, idx, p.test.x)
    preds = {cond: _per_step(p, idx, pred)[1] for cond, pred in examples.items()}
    zoom = _stretch(steps, int(round(ZOOM_S * p.fps)))
    t = steps[zoom] * dt
    fig, axes = plt.subplots(len(first), 1, figsize=(10, 2.2 * len(first) + 0.6), sharex=True, squeeze=False)
    for k, col in enumerate(first):
        ax = axes[k, 0]
        ax.plot(*_broken(t, truth[zoom, col], step=dt), "k-", lw=2.5, label="ground truth")
        for cond, pred in preds.items():
            ax.plot(*_broken(t, pred[zoom, col], step=dt), lw=1, label=cond)
        ax.set_ylabel(f"{p.feature_names[col]} [{p.units[p.feature_names[col]]}]")
    axes[0, 0].legend(fontsize=8, ncol=4, loc="upper right")
    axes[-1, 0].set_xlabel("time in the episode [s] (gaps: no complete window, a value was missing)")
    fig.suptitle(f"{names[0]}: estimation against ground truth\n{_where(p, idx)}", fontsize=10)
    fig.tight_layout()
    fig.savefig(fig_dir / "estimation_over_time.png", dpi=110)
    plt.close(fig)
    out["estimation"] = "figures/estimation_over_time.png"

    marker_group = names[1] if len(names) > 1 else names[0]
    mcols = p.target_cols[marker_group]
    if len(mcols) >= 2:
        midx = _trace(p, mcols)
        warmup = p.test.x.shape[1] // 4  # a window's first steps have no context: their jumps hide the path
        msteps, mtruth = _per_step(p, midx, p.test.x, warmup)
        # The point (columns sharing a name prefix, e.g. marker_f1_m05_x/_y/_z) that moves most; its two
        # most-moving coordinates.
        points: dict[str, list[int]] = {}
        for c in mcols:
            points.setdefault(p.feature_names[c].rsplit("_", 1)[0], []).append(c)
        var = np.nanvar(mtruth, axis=0)  # NaN: a marker not observed
        best = max(points.values(), key=lambda cs: var[cs].sum())
        cols = sorted(sorted(best, key=lambda c: -var[c])[:2]) if len(best) >= 2 else mcols[:2]
        fig, ax = plt.subplots(figsize=(6, 6))
        ax.plot(
            *_broken(msteps * dt, mtruth[:, cols[0]], mtruth[:, cols[1]], step=dt)[1:],
            "k-",
            lw=2.5,
            label="ground truth",
        )
        for cond, pred in examples.items():
            mp = _per_step(p, midx, pred, warmup)[1]
            ax.plot(*_broken(msteps * dt, mp[:, cols[0]], mp[:, cols[1]], step=dt)[1:], lw=1, label=cond)
        ax.set_xlabel(f"{p.feature_names[cols[0]]} [{p.units[p.feature_names[cols[0]]]}]")
        ax.set_ylabel(f"{p.feature_names[cols[1]]} [{p.units[p.feature_names[cols[1]]]}]")
        ax.set_title(
            f"{marker_group}: trajectory of the most-moving point\n{_where(p, midx)};\n"
            f"without the first {warmup} steps of each window (no context yet)",
            fontsize=9,
        )
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(fig_dir / "trajectory.png", dpi=110)
        plt.close(fig)
        out["trajectory"] = "figures/trajectory.png"

    unit = p.units[p.feature_names[first[0]]]
    fig, ax = plt.subplots(figsize=(10, 3.8))
    shown = [c for c in ("Complete", "Half", "Mixed") if c in preds] or [next(iter(preds))]
    for cond in shown:
        err = np.linalg.norm(preds[cond][zoom][:, first] - truth[zoom][:, first], axis=1)
        (line,) = ax.plot(*_broken(t, err, step=dt), lw=1, label=cond)
        worst = np.argsort(np.where(np.isnan(err), -np.inf, err))[-5:]  # NaN: truth not observed
        ax.plot(t[worst], err[worst], "v", color=line.get_color(), ms=8, label=f"{cond}: 5 worst points")
    ax.set_xlabel("time in the episode [s]")
    ax.set_ylabel(f"|error| of {names[0]} [{unit}]")
    ax.set_title(f"error over time; {_where(p, idx)}", fontsize=9)
    # below the axes, in one row: the plot keeps the figure's full width
    ax.legend(fontsize=8, ncol=2 * len(shown), loc="upper center", bbox_to_anchor=(0.5, -0.28), frameon=False)
    fig.tight_layout()
    fig.savefig(fig_dir / "error_over_time.png", dpi=110, bbox_inches="tight")  # the legend below included
    plt.close(fig)
    out["error"] = "figures/error_over_time.png"
    return out


def figure_compensation(curves: dict[str, Any], groups: list[str], fig_dir: Path) -> str:
    plt = _plt()
    fig_dir.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, len(groups), figsize=(5 * len(groups), 3.8), squeeze=False)
    for k, g in enumerate(groups):
        ax = axes[0, k]
        for curve in ("Original-only", "Synthetic-only", "Compensated"):
            pts = curves.get(curve, {})
            fr = sorted(float(f) for f in pts)
            if not fr:
                continue
            mean = [pts[str(f)][g]["mean"] for f in fr]
            std = [pts[str(f)][g]["std"] for f in fr]
            ax.errorbar([100 * f for f in fr], mean, yerr=std, marker="o", capsize=3, label=curve)
        complete = curves["Complete"]["1.0"][g]["mean"]
        ax.axhline(complete, color="k", ls="--", label="Complete")
        ax.set_xscale("log", base=2)
        ticks = sorted({100 * float(f) for pts in curves.values() for f in pts})
        ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
        ax.minorticks_off()
        ax.set_xlabel("original data kept [%]")
        ax.set_ylabel(f"{g} NRMSE [%]")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(fig_dir / "nrmse_vs_amount.png", dpi=110)
    plt.close(fig)
    return "figures/nrmse_vs_amount.png"


def _generators_line(experiment: str, cfg: Any) -> str:
    from .synth import describe_generator

    models = {"a": ("ttgan", "timegan"), "compensation": ("ttgan",), "b": ("cttgan", "ttgan")}[experiment]
    return "; ".join(describe_generator(cfg, m) for m in models)


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    return x


def write(
    out: Path, experiment: str, p: Prepared, cfg: Any, data_dir: str, result: dict[str, Any], seconds: float
) -> Path:
    """Write results.json (first: a figure that fails loses no number), report.md and the figures; returns
    the report path."""
    out.mkdir(parents=True, exist_ok=True)
    payload = {
        "experiment": experiment,
        "data": data_dir,
        "config": cfg.to_dict(),
        "seconds": round(seconds, 1),
        "feature_names": p.feature_names,
        "groups": p.groups,
        "result": {k: v for k, v in result.items() if k not in ("examples", "tsne_sets")},
    }
    (out / "results.json").write_text(json.dumps(_jsonable(payload), indent=1) + "\n")

    fig_dir = out / "figures"
    groups = list(p.target_cols)
    lines = [
        f"# psg experiment {experiment.upper()}",
        "",
        f"- data: `{data_dir}` ({len(p.feature_names)} features at {p.fps:g} Hz)",
        f"- groups evaluated: inputs = {len(p.input_cols)} features ({', '.join(p.groups['inputs'][:6])}"
        f"{', ...' if len(p.input_cols) > 6 else ''}); targets = "
        + ", ".join(f"`{g}` ({len(c)})" for g, c in p.target_cols.items()),
        f"- preset `{cfg.preset}`, {cfg.runs} run(s) per condition, seeds {cfg.seed}..{cfg.seed + cfg.runs - 1}; "
        f"windows of {cfg.window} steps; {len(p.train)} training / {len(p.val)} validation / {len(p.test)} test "
        f"windows (train {cfg.train_samples}, of them the last {cfg.val_samples} for validation, / test "
        f"{cfg.test_samples} samples per scenario)",
        f"- inference model: preset `{cfg.inference.preset}` {cfg.inference.model_args or ''}; wall time {seconds:.0f} s",
        f"- generative models (as trained): {_generators_line(experiment, cfg)}",
        "- NRMSE = RMSE / (max − min of the ground truth) per target group, in physical units, over the observed "
        "values of the unseen test set. Every run's seed, config and validation curve are in results.json.",
        "- comparisons: runs are paired by seed (same split, validation set and initial weights); the interval is "
        "a 95 % t-interval over the seeds' paired differences (a − b, NRMSE points, negative = a better), and the "
        "verdict is read from it: better / worse / no difference shown (the interval contains 0).",
    ]
    lines.append("")
    units = _group_units(p)
    if experiment == "a":
        for name, g in result["groups"].items():
            lines += [
                f"## {name}",
                "",
                f"{g['train_windows']} Complete / {g['half_windows']} Half training windows, "
                f"{g['test_windows']} test windows.",
                "",
            ]
            lines += _md_table(g["table"], groups, g["truth"]) + [""] + _truth_lines(g["truth"], units)
            lines += _windows_lines(g["windows"]) + [""]
            lines += _comparison_lines(g["comparisons"], g["truth"]) + [""]
        overall = result["groups"].get("Overall", {})
        for name, g in overall.get("by_scenario", {}).items():
            if name in result["groups"]:
                continue  # that scenario has its own models above
            lines += [
                f"## {name}: the Overall models on this scenario's test windows",
                "",
                f"{g['test_windows']} test windows; NRMSE normalised by this subset's range. The models were "
                "trained on every scenario (Overall), not on this one alone.",
                "",
            ]
            lines += _md_table(g["table"], groups, g["truth"]) + [""] + _truth_lines(g["truth"], units) + [""]
            lines += _comparison_lines(g["comparisons"], g["truth"]) + [""]
        lines += [_steps_note(cfg), ""]
        if result["predictive"]:
            lines += [
                "## Predictive scores (train on synthetic, test on real Half windows; MAE, lower is better)",
                "",
                "| set | TTGAN protocol | TimeGAN protocol |",
                "|---|---|---|",
            ]
            for name in ("TTGAN", "TimeGAN"):
                a = [r[name]["ttgan_protocol"] for r in result["predictive"]]
                b = [r[name]["timegan_protocol"] for r in result["predictive"]]
                lines.append(
                    f"| {name} | {np.mean(a):.4f} ± {np.std(a, ddof=1) if len(a) > 1 else 0:.4f} | "
                    f"{np.mean(b):.4f} ± {np.std(b, ddof=1) if len(b) > 1 else 0:.4f} |"
                )
            lines.append("")
        if result.get("tsne_sets"):
            from psg.metrics import pca_tsne_plots

            sets = result["tsne_sets"]
            for name in ("TTGAN", "TimeGAN"):
                n = min(cfg.tsne_points, len(sets["real"]), len(sets[name]))
                pca_tsne_plots(
                    sets["real"],
                    sets[name],
                    fig_dir / f"tsne_{name.lower()}",
                    n=n,
                    seed=cfg.seed,
                    perplexity=float(min(40, max(2, 2 * n // 3 - 1))),
                    model=name,
                )
                lines += [
                    f"![t-SNE, real Half vs {name}](figures/tsne_{name.lower()}/tsne.png) "
                    f"![PCA, real Half vs {name}](figures/tsne_{name.lower()}/pca.png)",
                    "",
                ]
        with warnings.catch_warnings():  # nanvar over a marker never observed in a window warns; it is a gap
            warnings.simplefilter("ignore", RuntimeWarning)
            figs = figures_a(p, result["examples"], fig_dir) if result["examples"] else {}
        lines += [f"![{k}]({v})" for k, v in figs.items()] + [""]
    elif experiment == "compensation":
        lines += ["## NRMSE against the amount of original data", ""]
        for curve, pts in result["curves"].items():
            for frac, row in pts.items():
                lines.append(
                    f"- {curve} at {100 * float(frac):g} %: " + ", ".join(f"{g} {_pm(row[g])} %" for g in groups)
                )
        lines += [""] + _truth_lines(result["truth"], units) + ["", _steps_note(cfg), ""]
        lines += _windows_lines(result["windows"]) + [""]
        for c in result["comparisons"]:
            lines += _comparison_lines([c], result["truth"], f" (at {100 * c['fraction']:g} % original)")
        lines += ["", f"![NRMSE against data amount]({figure_compensation(result['curves'], groups, fig_dir)})", ""]
    elif experiment == "b":
        for b, s in result["skews"].items():
            lines += [
                f"## Skew: {100 * cfg.skew_fraction:g} % of `{b}` removed ({s['removed_windows']} of "
                f"{s['train_windows']} windows)",
                "",
                "Whole test set:",
                "",
            ]
            lines += _md_table(s["table"], groups, s["truth"]) + [""] + _truth_lines(s["truth"], units)
            lines += [
                "",
                f"Test windows of `{b}` only (NRMSE normalised by the range of this subset's ground truth):",
                "",
            ]
            lines += _md_table(s["table_skewed_behaviour"], groups, s["truth_skewed_behaviour"]) + [""]
            lines += _truth_lines(s["truth_skewed_behaviour"], units) + [""]
            for c in s["comparisons"]:
                truth = s["truth_skewed_behaviour"] if c["test"] != "all" else s["truth"]
                where = f" (on `{b}`)" if c["test"] != "all" else " (whole test set)"
                lines += _comparison_lines([c], truth, where)
            lines.append("")
        lines += _windows_lines(result["windows"]) + [""]
        lines += [_steps_note(cfg), ""]
    report = out / "report.md"
    report.write_text("\n".join(lines) + "\n")
    return report
