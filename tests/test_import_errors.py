"""A bad map is rejected before anything is written, naming the map key and the file's real variables."""

from __future__ import annotations

import numpy as np
import pytest

import psg.dataset as D
from _import_util import PSC_MAP, PSF_MAP, cli, psc_arrays, psf_arrays, write_mat_v5, write_mat_v73, write_npz
from psg.dataset.import_ import MapError, SourceFileError, import_recordings, parse_map

PSF_VARIABLES = ["Flex (40, 1)", "Force (40, 1)", "Pressure (40, 1)", "X_markers (40, 8)", "Y_markers (40, 8)"]


def _psf_map(tmp_path, edit=lambda s: s):
    p = tmp_path / "psf.toml"
    p.write_text(edit(PSF_MAP.read_text()))
    return p


def _import_fails(tmp_path, arrays, map_path, name="psf_osc_free.mat", write=write_mat_v5) -> MapError:
    """Import one file and return the MapError; nothing may be written."""
    rec = write(tmp_path / name, arrays)
    out = tmp_path / "out"
    with pytest.raises(MapError) as info:
        import_recordings([rec], map_path, out)
    assert not out.exists() and not list(tmp_path.glob(".out.importing-*"))
    return info.value


def _names_real_variables(err: MapError, expected=PSF_VARIABLES):
    msg = str(err)
    for v in expected:
        assert v in msg, f"{v!r} not in {msg!r}"
    assert set(err.variables) >= {v.split(" ")[0] for v in expected}


def test_unknown_variable(tmp_path):
    err = _import_fails(
        tmp_path, psf_arrays(), _psf_map(tmp_path, lambda s: s.replace('source = "Force"', 'source = "Forces"'))
    )
    assert err.key == "feature#3.source" and err.field == "feature#3.source"
    assert "unknown variable 'Forces'" in str(err) and "did you mean 'Force'" in str(err)
    assert str(PSF_MAP.name) in str(err)  # the map file is named
    _names_real_variables(err)


def test_index_out_of_range(tmp_path):
    edit = lambda s: s.replace('source = "Flex"', 'source = "X_markers"\nindex = [8]')  # N x 8: 0..7
    err = _import_fails(tmp_path, psf_arrays(), _psf_map(tmp_path, edit))
    assert err.key == "feature#2.index" and "out of range" in str(err) and "(40, 8)" in str(err)
    _names_real_variables(err)


def test_too_many_indices(tmp_path):
    edit = lambda s: s.replace('source = "Flex"', 'source = "Flex"\nindex = [0, 0]')
    err = _import_fails(tmp_path, psf_arrays(), _psf_map(tmp_path, edit))
    assert err.key == "feature#2.index" and "2 entries" in str(err)
    _names_real_variables(err)


def test_array_without_placeholder_or_index(tmp_path):
    """X_markers is N x 8: a plain name would be 8 values per sample for one feature."""
    edit = lambda s: s.replace('name = "marker_{i:02d}_x"', 'name = "marker_x"')
    err = _import_fails(tmp_path, psf_arrays(), _psf_map(tmp_path, edit))
    assert err.key == "feature#4.index" and "8 values per sample" in str(err) and "{i}" in str(err)
    _names_real_variables(err)


def test_placeholders_do_not_match_the_array(tmp_path):
    """PSC markers are N x 3 x 6: one placeholder cannot expand two axes."""
    p = tmp_path / "psc.toml"
    p.write_text(PSC_MAP.read_text().replace('name = "marker_{i}_{j}_y"', 'name = "marker_{i}_y"'))
    err = _import_fails(tmp_path, psc_arrays(), p, name="psc_osc.mat", write=write_mat_v73)
    assert err.key == "feature#4.name" and "2 axes (3, 6)" in str(err)
    _names_real_variables(
        err,
        [
            "Flex (30, 3)",
            "Pressure_voltage (30, 3)",
            "X_markers (30, 3, 6)",
            "Y_markers (30, 3, 6)",
            "Z_markers (30, 3, 6)",
        ],
    )


def test_mixed_lengths(tmp_path):
    a = psf_arrays()
    a["Force"] = a["Force"][:-1]
    err = _import_fails(tmp_path, a, PSF_MAP)
    assert err.key == "feature#3.source" and "mixed lengths" in str(err) and "39 samples" in str(err)
    _names_real_variables(err, ["Force (39, 1)", "Flex (40, 1)", "X_markers (40, 8)"])


def test_nan_is_rejected_by_default(tmp_path):
    a = psf_arrays()
    a["Y_markers"][[5, 9], 3] = np.nan
    err = _import_fails(tmp_path, a, PSF_MAP)
    assert (
        err.key == "feature#5.source"
        and "NaN in 2 samples (first at sample 5)" in str(err)
        and 'on_nan = "missing"' in str(err)
    )
    _names_real_variables(err)


def test_infinite_values_are_rejected(tmp_path):
    a = psf_arrays()
    a["Pressure"][3, 0] = np.inf
    err = _import_fails(tmp_path, a, PSF_MAP)
    assert err.key == "feature#1.source" and "infinite" in str(err)
    _names_real_variables(err)


def test_cell_array_and_text_cannot_be_features(tmp_path):
    a = {**psf_arrays(), "Notes": np.array([["a"], ["bc"]], dtype=object), "Who": "rig 2"}
    err = _import_fails(tmp_path, a, _psf_map(tmp_path, lambda s: s.replace('source = "Force"', 'source = "Notes"')))
    assert err.key == "feature#3.source" and "cell array" in str(err)
    _names_real_variables(err, PSF_VARIABLES + ["Who (1,) text", "Notes (cell array"])
    err = _import_fails(tmp_path, a, _psf_map(tmp_path, lambda s: s.replace('source = "Force"', 'source = "Who"')))
    assert err.key == "feature#3.source" and "holds text" in str(err)


def test_label_that_varies_within_a_file(tmp_path):
    a = {**psf_arrays(), "Trial": np.arange(40.0).reshape(40, 1)}
    edit = lambda s: s.replace(
        "[[file]]", '[[feature]]\nname = "trial"\nsource = "Trial"\ngroup = "labels"\n\n[[file]]', 1
    )
    err = _import_fails(tmp_path, a, _psf_map(tmp_path, edit))
    assert err.key == "feature#6.source" and "found 40" in str(err)
    _names_real_variables(err, PSF_VARIABLES + ["Trial (40, 1)"])


def test_files_with_different_shapes(tmp_path):
    a, b = psf_arrays(), psf_arrays()
    b["Y_markers"] = b["Y_markers"][:, :6]
    paths = [write_mat_v5(tmp_path / "psf_osc_free.mat", a), write_mat_v5(tmp_path / "psf_osc_tip.mat", b)]
    with pytest.raises(MapError) as info:
        import_recordings(paths, PSF_MAP, tmp_path / "out")
    assert (
        info.value.key == "feature#5.source"
        and "psf_osc_tip.mat maps to 17 features but psf_osc_free.mat to 19" in str(info.value)
    )
    assert not (tmp_path / "out").exists()


def test_file_matching_no_rule(tmp_path):
    err = _import_fails(tmp_path, psf_arrays(), PSF_MAP, name="psf_session3.mat")
    assert (
        err.key == "file.path_glob"
        and "psf_session3.mat matches no [[file]] path_glob" in str(err)
        and "'*osc*free*'" in str(err)
    )


# --- the map on its own ------------------------------------------------------------------------
FEATURES = '[[feature]]\nname = "p"\nsource = "P"\nunit = "kPa"\ngroup = "inputs"\n[[feature]]\nname = "f"\nsource = "F"\nunit = "N"\ngroup = "targets.force"\n'


@pytest.mark.parametrize(
    "text, key, words",
    [
        (FEATURES, "dataset", "missing [dataset]"),
        ("[dataset]\nrobot = 'x'\n" + FEATURES, "dataset.fps", "missing: the sampling rate"),
        ("[dataset]\nfps = 0\n" + FEATURES, "dataset.fps", "must be > 0"),
        ("[dataset]\nfps = '10'\n" + FEATURES, "dataset.fps", "finite number"),
        ("[dataset]\nfps = 10\nfsp = 3\n" + FEATURES, "dataset.fsp", "unknown key"),
        ("[dataset]\nfps = 10\non_nan = 'zero'\n" + FEATURES, "dataset.on_nan", "'error', 'missing'"),
        (
            "[dataset]\nfps = 10\n" + FEATURES.replace('group = "inputs"', 'group = "input"'),
            "feature#1.group",
            "unknown group 'input'",
        ),
        (
            "[dataset]\nfps = 10\n" + FEATURES.replace('"targets.force"', '"targets"'),
            "feature#2.group",
            "targets.<sub-group>",
        ),
        ("[dataset]\nfps = 10\n" + FEATURES.replace('source = "P"', 'sorce = "P"'), "feature#1.sorce", "unknown key"),
        ("[dataset]\nfps = 10\n" + FEATURES.replace('unit = "N"\n', ""), "feature#2.unit", "every feature has a unit"),
        (
            "[dataset]\nfps = 10\n" + FEATURES.replace('name = "p"', 'name = "p_{n}"'),
            "feature#1.name",
            "unknown placeholder {n}",
        ),
        ("[dataset]\nfps = 10\n" + FEATURES.replace('name = "p"', 'name = "p_{j}"'), "feature#1.name", "in that order"),
        (
            "[dataset]\nfps = 10\n" + FEATURES.replace('name = "p"', 'name = "timestamp"'),
            "feature#1.name",
            "quality column",
        ),
        (
            "[dataset]\nfps = 10\n"
            + FEATURES.replace("index", "x").replace('source = "P"', 'source = "P"\nindex = "0"'),
            "feature#1.index",
            "list of integers",
        ),
        (
            "[dataset]\nfps = 10\n" + FEATURES.replace('"targets.force"', '"inputs"'),
            "feature.group",
            "no feature has group 'targets'",
        ),
        ("[dataset]\nfps = 10\n" + FEATURES + '[[file]]\nscenario = "a"\n', "file#1.path_glob", "missing"),
        (
            "[dataset]\nfps = 10\n" + FEATURES + '[[file]]\npath_glob = "*"\nsample_count = 3\n',
            "file#1.sample_count",
            "unknown key",
        ),
        (
            "[dataset]\nfps = 10\n" + FEATURES + '[[file]]\npath_glob = "*"\nlabels = { file = "x" }\n',
            "file#1.labels.file",
            "writes itself",
        ),
        ("[dataset\nfps = 10\n", None, "not valid TOML"),
    ],
)
def test_bad_map(text, key, words):
    with pytest.raises(MapError) as info:
        parse_map(text, "bad.toml")
    assert info.value.key == key and words in str(info.value) and "bad.toml" in str(info.value)
    if key:
        assert repr(key) in str(info.value)  # "field 'dataset.fps'"


def test_out_must_be_new_or_empty(tmp_path):
    rec = write_mat_v5(tmp_path / "psf_osc_free.mat", psf_arrays())
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    with pytest.raises(D.DatasetExistsError):
        import_recordings([rec], PSF_MAP, out)
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
    (out / "keep.txt").unlink()  # an empty directory is fine
    assert D.check(import_recordings([rec], PSF_MAP, out).root) == []


def test_unsupported_and_missing_files(tmp_path):
    (tmp_path / "rec.xlsx").write_bytes(b"PK\x03\x04")
    with pytest.raises(SourceFileError, match="unsupported format '.xlsx'"):
        import_recordings([tmp_path / "rec.xlsx"], PSF_MAP, tmp_path / "o")
    (tmp_path / "psf_osc_free.npz").write_bytes(b"not a zip")
    with pytest.raises(SourceFileError, match="unreadable .npz"):
        import_recordings([tmp_path / "psf_osc_free.npz"], PSF_MAP, tmp_path / "o")
    (tmp_path / "psf_osc_free.parquet").write_bytes(b"PAR1 truncated")
    with pytest.raises(SourceFileError, match="unreadable parquet file"):
        import_recordings([tmp_path / "psf_osc_free.parquet"], PSF_MAP, tmp_path / "o")
    (tmp_path / "psf_osc_free.mat").write_bytes(b"MATLAB 5.0 MAT-file, but cut short")
    with pytest.raises(SourceFileError, match="unreadable MATLAB file"):
        import_recordings([tmp_path / "psf_osc_free.mat"], PSF_MAP, tmp_path / "o")
    with pytest.raises(SourceFileError, match="no such file"):
        import_recordings([tmp_path / "psf_osc_tip.mat"], PSF_MAP, tmp_path / "o")
    assert not (tmp_path / "o").exists()


def test_cli_reports_the_error_and_exits_1(tmp_path):
    rec = write_npz(tmp_path / "psf_osc_free.npz", {k: v for k, v in psf_arrays().items() if k != "Force"})
    r = cli("import", rec, "--map", PSF_MAP, "--out", tmp_path / "out")
    assert r.returncode == 1 and r.stdout == ""
    assert (
        "field 'feature#3.source'" in r.stderr
        and "unknown variable 'Force'" in r.stderr
        and "X_markers (40, 8)" in r.stderr
    )
    assert not (tmp_path / "out").exists()
    r = cli("import", rec, "--map", tmp_path / "nope.toml", "--out", tmp_path / "out")
    assert r.returncode == 1 and "cannot read the map" in r.stderr


def test_label_given_twice_and_label_keys_that_differ(tmp_path):
    a = {**psf_arrays(), "Scenario": "osc-free"}
    edit = lambda s: s.replace(
        "[[file]]", '[[feature]]\nname = "scenario"\nsource = "Scenario"\ngroup = "labels"\n\n[[file]]', 1
    )
    err = _import_fails(tmp_path, a, _psf_map(tmp_path, edit))
    assert err.key == "file#1.scenario" and "given by both [[file]] and a label feature" in str(err)

    edit = lambda s: s.replace('scenario = "osc-tip"\n', 'scenario = "osc-tip"\nlabels = { day = 2 }\n')
    paths = [write_mat_v5(tmp_path / f"psf_{sc}.mat", psf_arrays()) for sc in ("osc_free", "osc_tip")]
    with pytest.raises(MapError) as info:
        import_recordings(paths, _psf_map(tmp_path, edit), tmp_path / "out")
    assert info.value.key == "file" and "psf_osc_tip.mat has labels ['behaviour', 'day', 'scenario']" in str(info.value)


@pytest.mark.parametrize(
    "name, words",
    [
        ("psf_osc_free.csv", "not a text CSV file: byte"),
        ("psf_osc_free.npy", "not a NumPy .npy file"),
    ],
)
def test_random_bytes_are_named_and_never_met_with_unpickling_advice(tmp_path, name, words):
    rec = tmp_path / name
    rec.write_bytes(bytes(np.random.default_rng(1).integers(0, 256, 3000, dtype=np.uint8)) + b"\xde\xad")
    rec.write_bytes(b"\xde" + rec.read_bytes())  # never valid UTF-8 nor a .npy header
    with pytest.raises(SourceFileError) as exc:
        import_recordings([rec], PSF_MAP, tmp_path / "o")
    msg = str(exc.value)
    assert str(rec) in msg and words in msg and "allow_pickle" not in msg
    assert not (tmp_path / "o").exists()


def test_an_object_array_is_refused_without_suggesting_allow_pickle(tmp_path):
    from psg.dataset.import_ import PickleRefusedError

    rec = tmp_path / "psf_osc_free.npy"
    np.save(rec, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(PickleRefusedError, match="never loads pickles") as exc:
        import_recordings([rec], PSF_MAP, tmp_path / "o")
    assert "allow_pickle" not in str(exc.value)
