"""Experiments A, compensation and B (issue 6). Each returns a plain dict that
results.json stores as is and report.py turns into tables and figures."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import numpy as np

from psg.metrics.nrmse import nrmse_by_group, truth_quality_by_group

from . import resume
from .compare import by_seed, compare
from .data import ExperimentError, Prepared, Windows, first_part, restrict
from .jobs import Job, Jobs
from .runs import Scored, augmented, fit_and_score, summarise
from .synth import sample_windows, train_generator

Log = Callable[[str], None]


def _slug(name: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in name).strip("_") or "x"


def _table(records: list[dict[str, Any]], groups: list[str]) -> dict[str, dict[str, Any]]:
    """condition -> target group -> mean/std/values over runs."""
    out: dict[str, dict[str, Any]] = {}
    for cond in dict.fromkeys(r["condition"] for r in records):
        rows = [r for r in records if r["condition"] == cond]
        out[cond] = {g: summarise([r["nrmse"][g] for r in rows]) for g in groups}
    return out


def windows_info(p: Prepared, scenario: str | None = None) -> dict[str, Any]:
    """How many windows were used, how many dropped for a missing input (and which), and what share of the
    used windows' target values is masked (not observed), per target group. ``p`` is already restricted to
    ``scenario`` (None: Overall)."""
    parts = {"train": p.train, "val": p.val, "test": p.test}
    used = sum(len(w) for w in parts.values())
    dropped = p.dropped_windows(scenario)
    n_dropped = sum(dropped.values())
    x = np.concatenate([w.x for w in parts.values()])
    return {
        "used": used,
        "dropped_missing_input": n_dropped,
        "used_fraction": used / (used + n_dropped) if used + n_dropped else 0.0,
        "targets_masked_fraction": {g: float(np.isnan(x[:, :, cols]).mean()) for g, cols in p.target_cols.items()},
        "used_by_split": {k: len(w) for k, w in parts.items()},
        "dropped_by_split": dropped,
        "dropped_by_input": p.dropped_by_input(scenario),
        "windows_with_a_masked_target": int(
            np.isnan(x[:, :, [c for cs in p.target_cols.values() for c in cs]]).any(axis=(1, 2)).sum()
        ),
    }


def comparisons_a(
    table: dict[str, dict[str, Any]], records: list[dict[str, Any]], groups: list[str], key: str = "nrmse"
) -> list[dict[str, Any]]:
    """Mixed vs Half, vs Complete and vs the best augmentation (lowest mean per group, chosen after the fact,
    which favours the augmentation), paired by seed."""
    runs = by_seed(records, key)
    out: list[dict[str, Any]] = []
    for g in groups:
        for other in ("Half", "Complete"):
            if "Mixed" in runs and other in runs:
                out += compare(runs, "Mixed", other, [g])
        augs = [c for c in table if c.startswith("Half + ")]
        if "Mixed" in runs and augs:
            best = min(augs, key=lambda c: table[c][g]["mean"])
            out += [{**c, "best_augmentation": True} for c in compare(runs, "Mixed", best, [g])]
        if "Complete" in runs and "Half" in runs:
            out += compare(runs, "Complete", "Half", [g])
    return out


def _truth(p: Prepared, mask: np.ndarray | None = None) -> dict[str, dict[str, Any]]:
    """Signal-to-noise etc. of each target group's test ground truth (or of the masked windows)."""
    mask = np.ones(len(p.test), dtype=bool) if mask is None else mask
    return truth_quality_by_group(p.test.x[mask], p.target_cols, episodes=p.test.episode[mask])


def _by_scenario(p: Prepared, prediction: np.ndarray) -> dict[str, dict[str, float]]:
    """NRMSE per target group on each scenario's test windows (normalised by that subset's range)."""
    return {
        s: nrmse_by_group(prediction[p.test.scenario == s], p.test.x[p.test.scenario == s], p.target_cols)
        for s in p.scenarios
        if (p.test.scenario == s).any()
    }


def _scaled(p: Prepared, x: np.ndarray) -> np.ndarray:
    return p.scaler.transform(x)


def _predictive(p: Prepared, real: Windows, synth: dict[str, np.ndarray], cfg: Any, seed: int) -> dict[str, Any]:
    """TSTR predictive scores (both protocols) of each synthetic set against the real windows it imitates."""
    from psg.metrics import predictive_score_timegan, predictive_score_ttgan

    real_s = _scaled(p, real.x)
    out = {}
    for name, x in synth.items():
        xs = _scaled(p, x)
        out[name] = {
            "ttgan_protocol": predictive_score_ttgan(real_s, xs, epochs=cfg.predictive_epochs, seed=seed),
            "timegan_protocol": predictive_score_timegan(real_s, xs, iterations=cfg.predictive_iterations, seed=seed),
        }
    return out


def _a_set(q: Prepared, cond: str, seed: int, ttgan_dir: Path | None) -> np.ndarray:
    """Experiment A's training set ``cond`` of run ``seed`` (n, T, F), physical units."""
    if cond == "Complete":
        return q.train.x
    if cond == "Half":
        return q.half.x
    if cond.startswith("Half + "):
        return augmented(q, q.half, cond.removeprefix("Half + "), seed)
    assert ttgan_dir is not None
    synth = sample_windows(ttgan_dir, len(q.half), seed)  # as many synthetic windows as Half has
    return synth if cond == "Synthetic" else np.concatenate([q.half.x, synth])


def _fit_a(q: Prepared, cfg: Any, cond: str, seed: int, ttgan_dir: Path | None) -> Scored:
    return fit_and_score(q, _a_set(q, cond, seed, ttgan_dir), cfg, seed, cond)


def _a_predictive(q: Prepared, cfg: Any, seed: int, ttgan_dir: Path, timegan_dir: Path) -> dict[str, Any]:
    real = q.half.complete()  # the scores compare whole windows
    synth = {name: sample_windows(d, len(q.half), seed) for name, d in (("TTGAN", ttgan_dir), ("TimeGAN", timegan_dir))}
    return {"seed": seed, **_predictive(q, real, synth, cfg, seed)}


def _jobs(cfg: Any, log: Log) -> Jobs:
    """The experiment's trainings, ``cfg.workers`` at a time; children leave results in the run store."""
    store = resume.current()
    return Jobs(cfg.workers, None if store is None else store.root / "jobs", log=log)


def run_a(p: Prepared, cfg: Any, gen_dir: Path, log: Log) -> dict[str, Any]:
    groups = (list(p.scenarios) if cfg.per_scenario and len(p.scenarios) > 1 else []) + ["Overall"]
    target_groups = list(p.target_cols)
    result: dict[str, Any] = {"groups": {}, "predictive": [], "examples": {}}
    conditions = ["Complete", "Half", "Synthetic", "Mixed"] + [f"Half + {m}" for m in cfg.augmentations]
    for group in groups:
        q = restrict(p, None if group == "Overall" else group)
        records: list[dict[str, Any]] = []
        with _jobs(cfg, log) as jobs:
            # Every run's trainings are submitted first (the GANs before the sets that need them), then
            # collected in order; with one worker each runs when submitted, as a plain loop would.
            submitted = []
            for r in range(cfg.runs):
                seed = cfg.seed + r
                log(f"A / {group} / run {r + 1}/{cfg.runs}: TTGAN on Half ({len(q.half)} windows)")
                ttgan_dir = gen_dir / f"a_{_slug(group)}_ttgan_{seed}"
                ttgan = jobs.submit(f"TTGAN {seed}", train_generator, q, q.half, cfg, "ttgan", seed, ttgan_dir)
                timegan = None
                if group == "Overall" and cfg.predictive:
                    tg_dir = gen_dir / f"a_overall_timegan_{seed}"
                    timegan = jobs.submit(f"TimeGAN {seed}", train_generator, q, q.half, cfg, "timegan", seed, tg_dir)
                scored = {
                    c: jobs.submit(f"{c} {seed}", _fit_a, q, cfg, c, seed, None)
                    for c in conditions
                    if c not in ("Synthetic", "Mixed")
                }
                submitted.append((r, seed, ttgan, timegan, scored))
            for r, seed, ttgan, timegan, scored in submitted:
                run_dir = ttgan.result()
                for c in ("Synthetic", "Mixed"):
                    scored[c] = jobs.submit(f"{c} {seed}", _fit_a, q, cfg, c, seed, run_dir)
                if timegan is not None:
                    tg_dir = timegan.result()
                    # As many synthetic windows as Half has, against Half's fully observed windows.
                    result["predictive"].append(
                        jobs.submit(f"predictive scores {seed}", _a_predictive, q, cfg, seed, run_dir, tg_dir)
                    )
                    if r == 0:
                        real = q.half.complete()  # the scores and t-SNE compare whole windows
                        result["tsne_sets"] = {
                            "real": _scaled(q, real.x),
                            "TTGAN": _scaled(q, sample_windows(run_dir, len(q.half), seed)),
                            "TimeGAN": _scaled(q, sample_windows(tg_dir, len(q.half), seed)),
                        }
            for r, _, _, _, scored in submitted:
                for cond in conditions:
                    s = scored[cond].result()
                    if group == "Overall" and len(p.scenarios) > 1:
                        s.record["nrmse_by_scenario"] = _by_scenario(q, s.prediction)
                    records.append(s.record)
                    log(f"  run {r + 1} {cond:<20} " + "  ".join(f"{g} {v:.2f} %" for g, v in s.nrmse.items()))
                    if group == "Overall" and r == 0 and cond in ("Complete", "Half", "Mixed"):
                        result["examples"][cond] = s.prediction
            result["predictive"] = [j.result() if isinstance(j, Job) else j for j in result["predictive"]]
        table = _table(records, target_groups)
        result["groups"][group] = {
            "runs": records,
            "table": table,
            "truth": _truth(q),
            "comparisons": comparisons_a(table, records, target_groups),
            "windows": windows_info(q, None if group == "Overall" else group),
            "train_windows": len(q.train),
            "half_windows": len(q.half),
            "val_windows": len(q.val),
            "test_windows": len(q.test),
        }
        if group == "Overall" and len(p.scenarios) > 1:  # the Overall models scored on each scenario's windows
            by_s = {}
            for s in p.scenarios:
                if not (q.test.scenario == s).any():
                    continue
                scen_records = [{**r, "nrmse": r["nrmse_by_scenario"][s]} for r in records]
                s_table = _table(scen_records, target_groups)
                by_s[s] = {
                    "table": s_table,
                    "truth": _truth(q, q.test.scenario == s),
                    "comparisons": comparisons_a(s_table, scen_records, target_groups),
                    "windows": windows_info(restrict(q, s), s),
                    "test_windows": int((q.test.scenario == s).sum()),
                }
            result["groups"][group]["by_scenario"] = by_s
    return result


def _compensation_set(original: Windows, curve: str, full: int, seed: int, gen_dir: Path) -> np.ndarray:
    """The compensation experiment's set ``curve``: the original part, TTGAN windows up to the full size, or both."""
    if curve == "Original-only":
        return original.x
    synth = sample_windows(gen_dir, full, seed)
    return synth if curve == "Synthetic-only" else np.concatenate([original.x, synth[: full - len(original)]])


def _fit_compensation(
    p: Prepared, cfg: Any, original: Windows, curve: str, frac: float, seed: int, gen_dir: Path
) -> Scored:
    return fit_and_score(
        p, _compensation_set(original, curve, len(p.train), seed, gen_dir), cfg, seed, f"{curve} {frac:g}"
    )


def run_compensation(p: Prepared, cfg: Any, gen_dir: Path, log: Log) -> dict[str, Any]:
    target_groups = list(p.target_cols)
    full = len(p.train)
    records: list[dict[str, Any]] = []
    with _jobs(cfg, log) as jobs:
        submitted = []  # (seed, the Complete job, [(fraction, original windows, the GAN job)])
        for r in range(cfg.runs):
            seed = cfg.seed + r
            complete = jobs.submit(f"Complete {seed}", fit_and_score, p, p.train.x, cfg, seed, "Complete")
            parts = []
            for frac in cfg.fractions:
                original = first_part(p.train, frac)
                log(f"compensation / run {r + 1}/{cfg.runs} / {frac:g}: {len(original)} original windows")
                d = gen_dir / f"c_{frac:g}_ttgan_{seed}"
                gen = jobs.submit(f"TTGAN {frac:g} {seed}", train_generator, p, original, cfg, "ttgan", seed, d)
                parts.append((frac, original, gen))
            submitted.append((seed, complete, parts))
        pending = []  # (seed, fraction, curve, job) in report order
        for seed, complete, parts in submitted:
            pending.append((seed, 1.0, "Complete", complete))
            for frac, original, gen in parts:
                curves = ["Original-only", "Synthetic-only", "Compensated"] if frac < 1.0 else ["Synthetic-only"]
                for curve in curves:  # at 100 % Original-only and Compensated would just be Complete again
                    job = jobs.submit(
                        f"{curve} {frac:g} {seed}", _fit_compensation, p, cfg, original, curve, frac, seed, gen.result()
                    )
                    pending.append((seed, frac, curve, job))
        for seed, frac, curve, job in pending:
            scored = job.result()
            records.append({**scored.record, "fraction": frac, "curve": curve})
            log(f"  seed {seed} {frac:g} {curve:<15} " + "  ".join(f"{g} {v:.2f} %" for g, v in scored.nrmse.items()))
    curves: dict[str, dict[str, Any]] = {}
    for curve in ("Original-only", "Synthetic-only", "Compensated", "Complete"):
        rows = [x for x in records if x["curve"] == curve]
        fracs = sorted({x["fraction"] for x in rows}, reverse=True)
        curves[curve] = {
            str(f): {g: summarise([x["nrmse"][g] for x in rows if x["fraction"] == f]) for g in target_groups}
            for f in fracs
        }
    comparisons = []
    for frac in cfg.fractions:
        if frac >= 1.0:
            continue
        rows = [dict(x, condition=x["curve"]) for x in records if x["fraction"] in (frac,) or x["curve"] == "Complete"]
        runs = by_seed(rows)
        for other in ("Original-only", "Complete"):
            comparisons += [{**c, "fraction": frac} for c in compare(runs, "Compensated", other, target_groups)]
    return {
        "runs": records,
        "curves": curves,
        "comparisons": comparisons,
        "full_windows": full,
        "truth": _truth(p),
        "windows": windows_info(p),
    }


def _fit_b_mixed(
    p: Prepared, cfg: Any, skewed: Windows, cond: str, seed: int, gen_dir: Path, removed: int, label: str | None
) -> Scored:
    """Skewed plus as many generated windows as were removed (of the removed behaviour, for CTTGAN)."""
    return fit_and_score(
        p, np.concatenate([skewed.x, sample_windows(gen_dir, removed, seed, label=label)]), cfg, seed, cond
    )


def run_b(p: Prepared, cfg: Any, gen_dir: Path, log: Log) -> dict[str, Any]:
    if not p.has_behaviour:
        raise ExperimentError(
            "experiment B skews one behaviour, so every episode needs a 'behaviour' label in its "
            "metadata; this data set has none (import it with a behaviour per file, see docs/import.md)"
        )
    present = sorted(set(p.train.behaviour.tolist()))
    behaviours = list(cfg.skew_behaviours) or present
    unknown = [b for b in behaviours if b not in present]
    if unknown or len(present) < 2:
        raise ExperimentError(
            f"experiment B needs at least two behaviours and known names; the training data has "
            f"{present}, asked for {behaviours}"
        )
    target_groups = list(p.target_cols)
    result: dict[str, Any] = {"skews": {}, "windows": windows_info(p)}
    for b in behaviours:
        records: list[dict[str, Any]] = []
        is_b = p.train.behaviour == b
        kept_b = first_part(p.train.take(is_b), 1.0 - cfg.skew_fraction)
        skewed = Windows.concat([p.train.take(~is_b), kept_b])
        removed = len(p.train) - len(skewed)
        test_b = p.test.behaviour == b
        with _jobs(cfg, log) as jobs:
            submitted = []
            for r in range(cfg.runs):
                seed = cfg.seed + r
                log(f"B / skew {b} / run {r + 1}/{cfg.runs}: {removed} windows removed; CTTGAN and TTGAN on the rest")
                gens = {
                    m: jobs.submit(
                        f"{m.upper()} {b} {seed}",
                        train_generator,
                        *(p, skewed, cfg, m, seed, gen_dir / f"b_{_slug(b)}_{m}_{seed}"),
                        label="behaviour" if m == "cttgan" else None,
                    )
                    for m in ("cttgan", "ttgan")
                }
                base = {
                    c: jobs.submit(f"{c} {seed}", fit_and_score, p, x, cfg, seed, c)
                    for c, x in (("Complete", p.train.x), ("Skewed", skewed.x))
                }
                submitted.append((seed, gens, base))
            for seed, gens, jobs_of in submitted:
                for c, model, label in (("Mixed-CTTGAN", "cttgan", b), ("Mixed-TTGAN", "ttgan", None)):
                    run_dir = gens[model].result()
                    jobs_of[c] = jobs.submit(
                        f"{c} {seed}", _fit_b_mixed, p, cfg, skewed, c, seed, run_dir, removed, label
                    )
            for seed, _, jobs_of in submitted:
                for cond in ("Complete", "Skewed", "Mixed-CTTGAN", "Mixed-TTGAN"):
                    scored: Scored = jobs_of[cond].result()
                    on_b = nrmse_by_group(scored.prediction[test_b], p.test.x[test_b], p.target_cols)
                    records.append({**scored.record, "nrmse_skewed_behaviour": on_b})
                    log(f"  seed {seed} {cond:<13} " + "  ".join(f"{g} {v:.2f} %" for g, v in scored.nrmse.items()))
        table = _table(records, target_groups)
        table_b = {
            cond: {
                g: summarise([x["nrmse_skewed_behaviour"][g] for x in records if x["condition"] == cond])
                for g in target_groups
            }
            for cond in table
        }
        runs_b = by_seed(records, "nrmse_skewed_behaviour")
        comparisons = [
            {**c, "test": f"{b} only"}
            for other in ("Skewed", "Mixed-TTGAN")
            for c in compare(runs_b, "Mixed-CTTGAN", other, target_groups)
        ]
        comparisons += [
            {**c, "test": "all"} for c in compare(by_seed(records), "Mixed-CTTGAN", "Skewed", target_groups)
        ]
        result["skews"][b] = {
            "runs": records,
            "table": table,
            "table_skewed_behaviour": table_b,
            "comparisons": comparisons,
            "truth": _truth(p),
            "truth_skewed_behaviour": _truth(p, test_b),
            "removed_windows": removed,
            "train_windows": len(p.train),
        }
    return result
