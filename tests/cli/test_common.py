"""What every command shares: one-line usage errors and output paths checked before any work."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from abshape.cli import main
from abshape.cli.common import check_output_dir, check_output_file, looks_like_map_file
from abshape.core import AbshapeError


def one_line_error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    """Run the CLI; it must exit 2 with exactly one line on stderr and nothing on stdout."""
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == "" and "Traceback" not in err
    assert err.count("\n") == 1, err
    return err.strip()


@pytest.mark.parametrize(("argv", "expected"), [
    (["train", "rooms8-shaped", "--seed", "-1", "--seeds", "1"],
     "--seed is -1; give an integer >= 0"),
    (["train", "rooms8-shaped", "--seeds", "0"], "--seeds is 0; give an integer >= 1"),
    (["train", "rooms8-shaped", "--seeds", "two"], "--seeds is 'two'; give an integer >= 1"),
    (["train", "rooms8-shaped", "--steps", "-5"], "--steps is -5; give an integer >= 1"),
    (["train", "rooms8-shaped", "--workers", "0"], "--workers is 0; give an integer >= 1"),
    (["reproduce", "fig3a", "--runs", "0"], "--runs is 0; give an integer >= 1"),
    (["reproduce", "fig3a", "--workers", "-2"], "--workers is -2; give an integer >= 1"),
    (["analyze", "rooms4", "--time-limit", "0"], "--time-limit is 0; give an integer >= 1"),
])
def test_bad_integer_flags_are_one_line_before_any_work(capsys, monkeypatch, argv, expected):
    import abshape.experiments.tasks as tasks

    monkeypatch.setattr(tasks, "execute_spec", lambda *a: pytest.fail("trained anyway"))
    err = one_line_error(capsys, argv)
    assert err == f"abshape {argv[0]}: error: {expected} (see 'abshape {argv[0]} --help')"


def test_argparse_errors_are_one_line_too(capsys):
    err = one_line_error(capsys, ["train", "rooms8-shaped", "--sedes", "3"])
    assert err.startswith("abshape: error: unrecognized arguments: --sedes 3")
    err = one_line_error(capsys, ["solve"])
    assert "the following arguments are required: MAP" in err
    err = one_line_error(capsys, ["solve", "rooms4", "--level", "middle"])
    assert "invalid choice: 'middle'" in err


@pytest.mark.parametrize("argv", [
    ["train", "rooms4-q", "--seeds", "1", "--steps", "2000", "--out", "{bad}"],
    ["reproduce", "fig3a", "--runs", "1", "--out", "{bad}"],
    ["analyze", "rooms4", "--png", "{bad}"],
])
def test_unwritable_out_fails_before_any_work(tmp_path, capsys, monkeypatch, argv):
    import abshape.analysis
    import abshape.experiments.reproduce
    import abshape.experiments.tasks as tasks

    def no_work(*a, **k):
        pytest.fail("work started before the output path was checked")

    monkeypatch.setattr(tasks, "execute_spec", no_work)
    monkeypatch.setattr(abshape.experiments.reproduce, "reproduce", no_work)
    monkeypatch.setattr(abshape.analysis, "analyze_map", no_work)  # cmd_analyze imports it
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    bad = blocker / "out"
    err = one_line_error(capsys, [a.replace("{bad}", str(bad)) for a in argv])
    assert f"'{bad}': cannot create this folder: {blocker} is not a folder" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]  # nothing written


def test_dev_null_out_is_refused_for_train(capsys):
    err = one_line_error(capsys, ["train", "rooms4-q", "--seeds", "1", "--out", "/dev/null/x"])
    assert err == ("abshape train: error: --out '/dev/null/x': cannot create this folder: "
                   "/dev/null is not a folder; check the path")


def test_show_png_is_checked_before_the_map_is_loaded(tmp_path, capsys):
    # the map does not exist either: the path error comes first, as nothing is loaded yet
    err = one_line_error(capsys, ["show", "nosuchmap", "--png", str(tmp_path / "no" / "x.png")])
    assert f"cannot write PNG '{tmp_path / 'no' / 'x.png'}' (--png): {tmp_path / 'no'} does " \
           "not exist" in err
    err = one_line_error(capsys, ["show", "rooms4", "--png", str(tmp_path)])
    assert "it is a folder; give a file name" in err


def test_check_output_dir_accepts_creatable_and_refuses_the_rest(tmp_path, monkeypatch):
    check_output_dir(tmp_path)                       # exists, writable
    check_output_dir(tmp_path / "new" / "deeper")    # creatable ...
    assert not (tmp_path / "new").exists()           # ... and not created by the check
    f = tmp_path / "f"
    f.write_text("")
    with pytest.raises(AbshapeError, match=r"--out '.*f' is a file, not a folder"):
        check_output_dir(f)
    # as root every path is writable: pretend the folder is read-only
    monkeypatch.setattr(os, "access", lambda p, mode: Path(p) != tmp_path)
    with pytest.raises(AbshapeError, match="the folder is not writable"):
        check_output_dir(tmp_path, "--png")
    with pytest.raises(AbshapeError, match=f"{tmp_path} is not writable"):
        check_output_dir(tmp_path / "sub")
    with pytest.raises(AbshapeError, match=r"cannot write PNG .*: not writable"):
        check_output_file(tmp_path / "x.png", "--png", "PNG")


def test_looks_like_map_file(tmp_path):
    m = tmp_path / "five.txt"
    m.write_text("% my map\n\nSTART: 1 1\ngoal: b\n\n####\n#ab#\n####\n")
    j = tmp_path / "c.json"
    j.write_text('{"start": 1}')
    assert looks_like_map_file(m) and not looks_like_map_file(j)
    assert not looks_like_map_file(tmp_path / "missing.txt")


def test_a_closed_stdout_is_not_an_error(monkeypatch, capsys):
    import abshape.cli.config as config_cmd

    def closed(args):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(config_cmd, "cmd_list", closed)
    assert main(["config", "list"]) == 0
    assert capsys.readouterr().err == ""
