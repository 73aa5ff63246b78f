"""Pickles are never loaded: .pkl/.pickle, pickled .npy/.npz contents and disguised pickles are refused."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from _import_util import PSF_MAP, cli, psf_arrays
from psg.dataset.import_ import PickleRefusedError, import_recordings, read_recording


class Payload:
    """Unpickling this creates ``path``: proof that code ran. Nothing here may ever create it."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


@pytest.fixture
def sentinel(tmp_path):
    s = tmp_path / "unpickled-code-ran"
    live = tmp_path / "payload-is-live"
    pickle.loads(pickle.dumps(Payload(live))).close()  # the payload really runs when unpickled ...
    assert live.exists()
    yield s
    assert not s.exists()  # ... and the importer never unpickled it


@pytest.mark.parametrize("suffix", [".pkl", ".pickle"])
def test_pickle_file_is_refused_with_the_reason(tmp_path, sentinel, suffix):
    p = tmp_path / f"psf_osc_free{suffix}"
    p.write_bytes(pickle.dumps({"Flex": Payload(sentinel)}))
    with pytest.raises(PickleRefusedError) as info:
        import_recordings([p], PSF_MAP, tmp_path / "out")
    assert "arbitrary code" in str(info.value) and p.name in str(info.value) and ".npz" in str(info.value)
    assert not (tmp_path / "out").exists()


def test_cli_refuses_pickle(tmp_path, sentinel):
    p = tmp_path / "psf_osc_free.pkl"
    p.write_bytes(pickle.dumps(Payload(sentinel)))
    r = cli("import", p, "--map", PSF_MAP, "--out", tmp_path / "out")
    assert r.returncode == 1 and "refusing to load a pickle" in r.stderr and "arbitrary code" in r.stderr


def test_npy_of_objects_is_refused(tmp_path, sentinel):
    p = tmp_path / "psf_osc_free.npy"
    np.save(p, np.array([Payload(sentinel)], dtype=object), allow_pickle=True)
    with pytest.raises(PickleRefusedError, match="arbitrary code"):
        read_recording(p)


def test_npz_with_an_object_array_is_refused_naming_it(tmp_path, sentinel):
    p = tmp_path / "psf_osc_free.npz"
    np.savez(p, **psf_arrays(), Meta=np.array([Payload(sentinel)], dtype=object))
    with pytest.raises(PickleRefusedError) as info:
        import_recordings([p], PSF_MAP, tmp_path / "out")
    assert info.value.field == "Meta" and "arbitrary code" in str(info.value)


@pytest.mark.parametrize("name", ["recording.dat", "recording.npy"])
def test_disguised_pickle_is_refused(tmp_path, sentinel, name):
    p = tmp_path / name
    p.write_bytes(pickle.dumps(Payload(sentinel), protocol=4))
    with pytest.raises(PickleRefusedError, match="arbitrary code"):
        read_recording(p)
