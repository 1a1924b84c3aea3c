"""Atomic results I/O: round trips, refusals, and no partial file after a failed write."""

from __future__ import annotations

import json

import numpy as np
import pytest

from abshape.agents.results import RunResult
from abshape.core import AbshapeError
from abshape.experiments import results as rio


def sample_run() -> RunResult:
    r = RunResult.empty_for_doc()
    r.exact_length = np.array([3.0, 2.5])
    r.eval_step = np.array([0, 10])
    return r


def test_text_and_json(tmp_path):
    rio.atomic_write_text(tmp_path / "a" / "b.txt", "x")
    assert (tmp_path / "a" / "b.txt").read_text() == "x"
    rio.atomic_write_json(tmp_path / "s.json", {"v": np.int64(3), "a": np.arange(2), "n": None})
    assert json.loads((tmp_path / "s.json").read_text()) == {"v": 3, "a": [0, 1], "n": None}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "s.json"]


def test_json_refuses_nan(tmp_path):
    with pytest.raises(AbshapeError, match="NaN"):
        rio.atomic_write_json(tmp_path / "s.json", {"x": float("nan")})
    assert not list(tmp_path.iterdir())


def test_run_round_trip_with_meta(tmp_path):
    run = sample_run()
    path = tmp_path / "runs" / "c" / "seed-0000.npz"
    rio.save_run(path, run, meta={"key": "abc", "seed": 0})
    back = rio.load_run(path)
    np.testing.assert_array_equal(back.exact_length, run.exact_length)
    assert back.config == run.config
    assert rio.load_run_meta(path) == {"key": "abc", "seed": 0}
    # Plain numpy can read it without pickle.
    with np.load(path, allow_pickle=False) as z:
        assert rio.META_KEY in z.files and "q_passive" in z.files


def test_object_arrays_refused(tmp_path):
    with pytest.raises(AbshapeError, match="dtype object"):
        rio.save_arrays(tmp_path / "x.npz", {"bad": np.array([{"a": 1}], dtype=object)})


def test_failed_write_leaves_nothing(tmp_path, monkeypatch):
    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(np, "savez", boom)
    with pytest.raises(RuntimeError):
        rio.save_run(tmp_path / "seed-0000.npz", sample_run())
    assert list(tmp_path.iterdir()) == []


def test_overwrite_is_atomic_replacement(tmp_path):
    p = tmp_path / "x.npz"
    rio.save_arrays(p, {"a": np.zeros(3)})
    rio.save_arrays(p, {"a": np.ones(2)})
    assert rio.load_arrays(p)["a"].tolist() == [1.0, 1.0]


def test_temporaries(tmp_path):
    (tmp_path / "d").mkdir()
    stray = tmp_path / "d" / ".seed-0001.npz.abc.tmp"
    stray.write_bytes(b"partial")
    assert rio.is_temporary(stray) and not rio.is_temporary(tmp_path / "seed-0001.npz")
    assert rio.remove_temporaries(tmp_path) == 1 and not stray.exists()


def test_unreadable_file(tmp_path):
    p = tmp_path / "x.npz"
    p.write_bytes(b"not a zip")
    with pytest.raises(AbshapeError, match="not a readable NPZ"):
        rio.load_arrays(p)
    with pytest.raises(AbshapeError, match="no run file"):
        rio.load_arrays(tmp_path / "missing.npz")


def test_a_file_this_process_wrote_is_not_parsed_again_until_it_changes(tmp_path, monkeypatch):
    import numpy as np

    from abshape.experiments import results

    path = tmp_path / "run.npz"
    results.save_arrays(path, {"a": np.arange(5), "s": np.array("meta")})
    opened = []
    real = np.load
    monkeypatch.setattr(np, "load", lambda *a, **k: opened.append(a) or real(*a, **k))
    got = results.load_arrays(path)
    assert opened == [] and got["a"].tolist() == [0, 1, 2, 3, 4] and str(got["s"]) == "meta"
    assert not got["a"].flags.writeable  # the kept copy cannot be changed by a reader
    got.pop("a")  # nor by changing the dict it came in
    assert set(results.load_arrays(path)) == {"a", "s"}
    # replaced behind our back (another process, another writer): read from disk
    with open(tmp_path / "other.npz", "wb") as handle:
        np.savez(handle, a=np.arange(3))
    (tmp_path / "other.npz").replace(path)
    assert results.load_arrays(path)["a"].tolist() == [0, 1, 2] and len(opened) == 1


def test_the_kept_arrays_stay_under_their_byte_budget(monkeypatch, tmp_path):
    import numpy as np

    from abshape.experiments import results

    recent = results._Recent()
    monkeypatch.setattr(recent, "MAX_BYTES", 3 * 800)
    monkeypatch.setattr(results, "_RECENT", recent)
    for i in range(5):
        results.save_arrays(tmp_path / f"{i}.npz", {"a": np.zeros(100)})  # 800 bytes each
    assert recent.bytes <= 3 * 800
    assert sorted(p.name for p in recent.entries) == ["2.npz", "3.npz", "4.npz"]
    assert results.load_arrays(tmp_path / "0.npz")["a"].tolist() == [0.0] * 100  # from disk
