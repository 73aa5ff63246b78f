"""Import round trip for every format: values, units, groups, labels; `check` passes; `load` reads it."""

from __future__ import annotations

import numpy as np
import pytest

import psg.dataset as D
from _import_util import (
    PSF_MAP,
    PSF_SCENARIOS,
    cli,
    psf_arrays,
    psf_csv_map,
    psf_expected,
    write_csv_columns,
    write_mat_v5,
    write_mat_v73,
    write_npy_structured,
    write_npz,
    write_parquet,
)
from psg.dataset.import_ import import_recordings

PSF_GROUPS = {
    "inputs": ["pressure", "flex"],
    "targets": {
        "force": ["force"],
        "markers": [f"marker_{i:02d}_x" for i in range(1, 9)] + [f"marker_{i:02d}_y" for i in range(1, 9)],
    },
    "labels": ["scenario", "behaviour"],
}

# format -> (suffix, writer, expected source_format); all but CSV use the shipped PSF map as is
FORMATS = {
    "csv": (".csv", write_csv_columns, "csv"),
    "parquet": (".parquet", write_parquet, "parquet"),
    "npy": (".npy", write_npy_structured, "npy"),
    "npz": (".npz", write_npz, "npz"),
    "mat-v5": (".mat", write_mat_v5, "mat-v5"),
    "mat-v7.3": (".mat", write_mat_v73, "mat-v7.3"),
}


def _assert_psf_dataset(root, recordings, fmt):
    checked = cli("check", root)
    assert checked.returncode == 0, checked.stderr
    ds = D.load(root, verify=True)
    assert ds.fps == 10.0 and ds.groups == PSF_GROUPS
    assert (
        ds.units["pressure"] == "kPa"
        and ds.units["flex"] == "V"
        and ds.units["force"] == "N"
        and ds.units["marker_08_y"] == "mm"
    )
    assert [e.scenario for e in ds.episodes] == ["osc-free", "osc-tip", "rand-free", "rand-tip"]
    assert [e.behaviour for e in ds.episodes] == ["free", "tip", "free", "tip"]
    for ep, arrays in zip(ds.episodes, recordings):
        assert ep.meta["source_format"] == fmt and ep.meta["complete"] is True
        for name, column in psf_expected(arrays).items():
            np.testing.assert_allclose(ep.data[:, ds.columns([name])[0]], column, rtol=1e-12, err_msg=name)
        np.testing.assert_array_equal(ep.quality.column("frame_index").to_numpy(), np.arange(len(ep)))
        np.testing.assert_allclose(ep.quality.column("timestamp").to_numpy(), np.arange(len(ep)) / 10.0)
    # the groups drive column selection: inputs and each target sub-group
    assert ds.columns(ds.groups["inputs"]) == [0, 1] and len(ds.columns(ds.groups["targets"]["markers"])) == 16


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_psf_round_trip(tmp_path, fmt):
    suffix, write, source_format = FORMATS[fmt]
    recordings = [psf_arrays(n=30 + k, seed=k) for k in range(4)]  # episodes of different lengths
    paths = [write(tmp_path / f"psf_{sc}{suffix}", a) for sc, a in zip(PSF_SCENARIOS, recordings)]
    map_path = PSF_MAP
    if fmt == "csv":
        map_path = tmp_path / "psf_csv.toml"
        map_path.write_text(psf_csv_map())
    out = tmp_path / "ds"
    r = cli("import", *paths, "--map", map_path, "--out", out)
    assert r.returncode == 0, r.stderr
    assert "4 files, 126 samples" in r.stdout and "targets.markers 16" in r.stdout
    _assert_psf_dataset(out, recordings, source_format)


def test_plain_npy_is_variable_array_indexed_by_column(tmp_path):
    """An unstructured .npy holds one variable, `array`; features pick its columns with index."""
    data = np.column_stack([np.linspace(0, 1, 20), np.linspace(5, 6, 20), np.linspace(-1, 1, 20)])
    np.save(tmp_path / "run.npy", data)
    (tmp_path / "m.toml").write_text(
        "[dataset]\nfps = 50\n"
        '[[feature]]\nname = "p"\nsource = "array"\nindex = [0]\nunit = "kPa"\nscale = 2.0\noffset = 1.0\ngroup = "inputs"\n'
        '[[feature]]\nname = "f_{i}"\nsource = "array"\nindex = []\nunit = "N"\ngroup = "targets.force"\n'
    )
    r = import_recordings([tmp_path / "run.npy"], tmp_path / "m.toml", tmp_path / "ds")
    ds = D.load(r.root)
    assert ds.fps == 50.0 and ds.feature_names == ["p", "f_1", "f_2", "f_3"] and ds.groups["labels"] == []
    np.testing.assert_allclose(ds.episodes[0].data[:, 0], data[:, 0] * 2.0 + 1.0)
    np.testing.assert_allclose(ds.episodes[0].data[:, 1:], data)
    assert D.check(r.root) == []


def test_mat_v73_transposes_back_to_matlab_shape(tmp_path):
    """MATLAB stores N x 3 x 6 as an HDF5 dataset (6, 3, N): the reader must undo it."""
    from psg.dataset.import_ import read_recording

    a = {"M": np.arange(5 * 3 * 6, dtype=float).reshape(5, 3, 6), "label": "osc-free"}
    rec = read_recording(write_mat_v73(tmp_path / "x.mat", a))
    assert rec.format == "mat-v7.3"
    np.testing.assert_array_equal(rec.variables["M"], a["M"])
    assert rec.variables["label"].tolist() == ["osc-free"]


def test_labels_read_from_the_file_and_nan_kept_as_missing(tmp_path):
    """A label feature takes a per-file constant from the recording; on_nan = "missing" flags NaN."""
    a = psf_arrays(n=12)
    a["Flex"][4, 0] = np.nan
    write_mat_v5(tmp_path / "r1.mat", {**a, "Trial": np.full((12, 1), 7.0), "Scenario": "osc-tip"})
    (tmp_path / "m.toml").write_text(
        '[dataset]\nfps = 10\non_nan = "missing"\n'
        '[[feature]]\nname = "flex"\nsource = "Flex"\nunit = "V"\ngroup = "inputs"\n'
        '[[feature]]\nname = "force"\nsource = "Force"\nunit = "N"\ngroup = "targets.force"\n'
        '[[feature]]\nname = "scenario"\nsource = "Scenario"\ngroup = "labels"\n'
        '[[feature]]\nname = "trial"\nsource = "Trial"\ngroup = "labels"\n'
    )
    r = import_recordings([tmp_path / "r1.mat"], tmp_path / "m.toml", tmp_path / "ds")
    assert D.check(r.root) == []
    ds = D.load(r.root)
    ep = ds.episodes[0]
    assert ep.scenario == "osc-tip" and ep.meta["trial"] == 7 and ds.groups["labels"] == ["scenario", "trial"]
    assert np.isnan(ep.data[4, 0]) and not np.isnan(np.delete(ep.data, 4, axis=0)).any()
    flags = ep.quality.column("flags").to_numpy()
    assert flags[4] & 1 and not (np.delete(flags, 4) & 1).any()


def test_struct_fields_row_vectors_and_plain_hdf5(tmp_path):
    """A 1x1 struct's fields are `struct.field` (v5 and v7.3); sample_axis reads a 1 x N row vector."""
    import h5py

    from psg.dataset.import_ import read_recording

    p, f = np.linspace(0, 1, 15), np.linspace(3, 4, 15)
    write_mat_v5(tmp_path / "s5.mat", {"rig": {"P": p.reshape(1, 15), "F": f.reshape(15, 1)}})
    with h5py.File(tmp_path / "s73.mat", "w", userblock_size=512) as h:  # a MATLAB struct is a group
        g = h.create_group("rig")
        g.attrs["MATLAB_class"] = np.bytes_(b"struct")
        for name, arr in {"P": p.reshape(1, 15), "F": f.reshape(15, 1)}.items():
            ds = g.create_dataset(name, data=arr.T)
            ds.attrs["MATLAB_class"] = np.bytes_(b"double")
    with h5py.File(tmp_path / "plain.h5", "w") as h:  # no MATLAB_class: taken as stored
        h.create_dataset("rig/P", data=p.reshape(1, 15))
        h.create_dataset("rig/F", data=f.reshape(15, 1))
    (tmp_path / "m.toml").write_text(
        "[dataset]\nfps = 10\n"
        '[[feature]]\nname = "p"\nsource = "rig.P"\nsample_axis = 1\nunit = "kPa"\ngroup = "inputs"\n'
        '[[feature]]\nname = "f"\nsource = "rig.F"\nunit = "N"\ngroup = "targets.force"\n'
    )
    for name in ("s5.mat", "s73.mat", "plain.h5"):
        assert read_recording(tmp_path / name).describe() == {"rig.F": "(15, 1)", "rig.P": "(1, 15)"}, name
        r = import_recordings([tmp_path / name], tmp_path / "m.toml", tmp_path / f"ds-{name}")
        ep = D.load(r.root).episodes[0]
        np.testing.assert_allclose(ep.data, np.column_stack([p, f]))


def test_parquet_nulls_and_csv_empty_cells_are_nan(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"P": pa.array([1.0, None, 3.0]), "F": pa.array([1, 2, 3])}), tmp_path / "r.parquet")
    (tmp_path / "r.csv").write_text("P,F\n1.0,1\n,2\n3.0,3\n")
    (tmp_path / "m.toml").write_text(
        '[dataset]\nfps = 10\non_nan = "missing"\n'
        '[[feature]]\nname = "p"\nsource = "P"\nunit = "kPa"\ngroup = "inputs"\n'
        '[[feature]]\nname = "f"\nsource = "F"\nunit = "N"\ngroup = "targets.force"\n'
    )
    for name in ("r.parquet", "r.csv"):
        r = import_recordings([tmp_path / name], tmp_path / "m.toml", tmp_path / f"ds-{name}")
        assert D.check(r.root) == []
        data = D.load(r.root).episodes[0].data
        np.testing.assert_array_equal(data, [[1.0, 1.0], [np.nan, 2.0], [3.0, 3.0]])


def test_dry_run_maps_everything_and_writes_nothing(tmp_path, capsys):
    from psg.dataset.__main__ import main

    paths = [write_npz(tmp_path / f"psf_{sc}.npz", psf_arrays(n=20, seed=k)) for k, sc in enumerate(PSF_SCENARIOS)]
    assert main(["import", *map(str, paths), "--map", str(PSF_MAP), "--out", str(tmp_path / "ds"), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("would import 4 files, 80 samples at 10 Hz, 19 features") and "nothing written" in out
    assert not (tmp_path / "ds").exists()
