"""Trainings side by side (psg.experiment.jobs): the same numbers as one after another, failures named."""

from __future__ import annotations

import json
import os

import pytest

from _experiment_util import write_finger_dataset
from psg.experiment import make_config, run_experiment
from psg.experiment.data import ExperimentError
from psg.experiment.jobs import Jobs, resolve_workers


def _quiet(_: str) -> None:
    pass


def _results(out) -> dict:
    return json.loads((out / "results.json").read_text())["result"]


@pytest.mark.parametrize("experiment", ["a", "compensation", "b"])
def test_two_workers_give_the_numbers_of_one(experiment, tmp_path):
    data = write_finger_dataset(tmp_path / "ds", gaps=True)
    runs = {}
    for workers in (1, 2):
        # Two seeds of A (one of the others), one augmentation, no t-SNE: seconds, and every job kind.
        cfg = make_config(
            "tiny", runs=2 if experiment == "a" else 1, augmentations=("jitter",), predictive=False, workers=workers
        )
        run_experiment(experiment, data, cfg, tmp_path / f"w{workers}", log=_quiet)
        runs[workers] = _results(tmp_path / f"w{workers}")
    strip = lambda res: json.dumps(res, sort_keys=True, default=str).replace('"seconds"', "")  # noqa: E731
    one, two = runs[1], runs[2]
    for res in (one, two):  # wall times differ; everything else must not
        for key in ("groups", "skews"):
            for block in res.get(key, {}).values():
                for r in block["runs"]:
                    r.pop("seconds")
        for r in res.get("runs", []):
            r.pop("seconds")
    assert strip(one) == strip(two)


def test_a_job_that_fails_in_its_worker_is_an_experiment_error_naming_it(tmp_path):
    def boom() -> int:
        raise RuntimeError("no")

    with Jobs(2, tmp_path) as jobs:
        ok = jobs.submit("fine", lambda: {"x": 1})
        bad = jobs.submit("Half 3", boom)
        assert ok.result() == {"x": 1}
        with pytest.raises(ExperimentError, match="Half 3 failed in its worker process"):
            bad.result()


def test_more_jobs_than_workers_all_finish_and_in_their_own_processes(tmp_path):
    lines: list[str] = []
    with Jobs(2, tmp_path, log=lines.append) as jobs:
        got = [jobs.submit(f"j{i}", lambda i=i: [i, os.getpid()]) for i in range(5)]
        values = [j.result() for j in got]
    assert [v[0] for v in values] == list(range(5))
    assert os.getpid() not in {v[1] for v in values}
    assert sorted(line.split(":")[0].strip() for line in lines) == [f"j{i}" for i in range(5)]  # each said done once
    assert all(": done in " in line for line in lines)


def test_workers_zero_is_one_per_core_and_negative_is_refused():
    assert resolve_workers(0) == min(len(os.sched_getaffinity(0)), 8)
    assert resolve_workers(3) == 3
    with pytest.raises(ValueError, match="workers must be >= 0"):
        resolve_workers(-1)
