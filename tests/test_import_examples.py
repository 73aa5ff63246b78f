"""The two worked examples of docs/import.md, run with exactly the shipped map files."""

from __future__ import annotations

import json

import numpy as np

import psg.dataset as D
from _import_util import (
    PSC_MAP,
    PSF_MAP,
    PSF_SCENARIOS,
    ROOT,
    cli,
    psc_arrays,
    psf_arrays,
    psf_expected,
    write_mat_v5,
    write_mat_v73,
)

DOC = ROOT / "docs" / "import.md"


def test_docs_show_the_shipped_maps_verbatim():
    doc = DOC.read_text()
    for m in (PSF_MAP, PSC_MAP):
        assert f"```toml\n{m.read_text()}```" in doc, f"docs/import.md does not show {m.name} as shipped"


def test_psf_example(tmp_path):
    """Single finger, MATLAB v5: Flex, Pressure, Force N x 1 and X/Y_markers N x 8, four scenarios."""
    recordings = {sc: psf_arrays(n=25, seed=k) for k, sc in enumerate(PSF_SCENARIOS)}
    paths = [write_mat_v5(tmp_path / f"psf_{sc}.mat", a) for sc, a in recordings.items()]
    out = tmp_path / "psf"
    r = cli("import", *paths, "--map", PSF_MAP, "--out", out)
    assert r.returncode == 0, r.stderr
    assert cli("check", out).returncode == 0
    ds = D.load(out)
    assert len(ds.groups["inputs"]) == 2 and {k: len(v) for k, v in ds.groups["targets"].items()} == {
        "force": 1,
        "markers": 16,
    }
    assert ds.scenarios == ["osc-free", "osc-tip", "rand-free", "rand-tip"]
    for ep, a in zip(ds.episodes, recordings.values()):
        for name, column in psf_expected(a).items():
            np.testing.assert_allclose(ep.data[:, ds.columns([name])[0]], column, err_msg=name)
    info = json.loads((out / "meta/info.json").read_text())
    assert info["source"] == "import" and info["import"]["robot"] == "psf" and info["import"]["map_file"] == "psf.toml"
    train, test = D.split(ds, train=15, test=10)  # the loader's per-scenario split works on it
    assert [len(e) for e in train] == [15] * 4 and [len(e) for e in test] == [10] * 4


def test_psc_example(tmp_path):
    """Continuum body, MATLAB v7.3: Flex, Pressure_voltage N x 3 and X/Y/Z_markers N x 3 x 6."""
    a_osc, a_rand = psc_arrays(n=30, seed=1), psc_arrays(n=24, seed=2)
    paths = [write_mat_v73(tmp_path / "psc_osc_01.mat", a_osc), write_mat_v73(tmp_path / "psc_rand_01.mat", a_rand)]
    out = tmp_path / "psc"
    r = cli("import", *paths, "--map", PSC_MAP, "--out", out)
    assert r.returncode == 0, r.stderr
    assert "inputs 6, targets.markers 54" in r.stdout
    assert cli("check", out).returncode == 0
    ds = D.load(out)
    assert ds.groups["inputs"] == ["flex_1", "flex_2", "flex_3", "pressure_1", "pressure_2", "pressure_3"]
    markers = ds.groups["targets"]["markers"]
    assert len(markers) == 54 and markers[:7] == [
        "marker_1_1_x",
        "marker_1_2_x",
        "marker_1_3_x",
        "marker_1_4_x",
        "marker_1_5_x",
        "marker_1_6_x",
        "marker_2_1_x",
    ]
    assert ds.groups["labels"] == ["scenario", "behaviour", "actuation"]
    assert [e.meta["actuation"] for e in ds.episodes] == ["oscillatory", "random"]
    assert len(D.select(ds, actuation="random").episodes) == 1
    for ep, a in zip(ds.episodes, (a_osc, a_rand)):
        col = lambda n, ep=ep: ep.data[:, ds.columns([n])[0]]
        np.testing.assert_allclose(col("flex_3"), a["Flex"][:, 2])
        np.testing.assert_allclose(col("pressure_2"), a["Pressure_voltage"][:, 1])
        for i in range(3):
            for j in range(6):
                for axis in "xyz":
                    np.testing.assert_allclose(
                        col(f"marker_{i + 1}_{j + 1}_{axis}"), a[f"{axis.upper()}_markers"][:, i, j]
                    )
        assert ep.meta["source_format"] == "mat-v7.3"
