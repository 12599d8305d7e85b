"""Bad arguments to every command: one line naming the argument, a non-zero exit, no traceback, nothing
written; dev scores printed and plotted with their true sign; progress lines where stderr is a log file."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from pats.ingest import ingest
from pats.release import write_release
from pats.synth import synthesize
from pats_cli.main import _Bar, _TrainBar, main


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    """A raw corpus, its corpus and released layout, and folders and files of the wrong kind."""
    root = tmp_path_factory.mktemp("cli_errors")
    synthesize(root / "raw", speakers=2, minutes=2, seed=0)
    ingest(root / "raw", root / "corpus", jobs=1)
    write_release(root / "corpus", root / "release")
    (root / "empty").mkdir()
    (root / "stuff").mkdir()
    (root / "stuff" / "notes.txt").write_text("not a corpus\n")
    (root / "file.txt").write_text("not a folder\n")
    (root / "broken").mkdir()
    (root / "broken" / "results.json").write_text("{")
    return root


def _snapshot(root: Path, skip: tuple[str, ...] = ()) -> dict[str, tuple[int, int]]:
    """Every path under root, files with their size and mtime (a folder's mtime moves with a skipped child)."""
    return {
        str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns) if p.is_file() else (-1, 0)
        for p in root.rglob("*")
        if not str(p.relative_to(root)).startswith(skip)
    }


def _one_error_line(output: str) -> str:
    """The output's only line besides click's usage hint; it must be the error."""
    lines = [ln for ln in output.splitlines() if ln.strip() and not ln.startswith(("Usage:", "Try '"))]
    assert len(lines) == 1 and lines[0].startswith("Error: "), output
    return lines[0]


def _refused(root: Path, argv: list[str], names: str, skip: tuple[str, ...] = (), env=None) -> str:
    """Run a command that must be refused; return its error line."""
    before = _snapshot(root, skip)
    result = CliRunner().invoke(main, argv, env=env)
    assert result.exit_code != 0, result.output
    assert isinstance(result.exception, SystemExit), repr(result.exception)  # a clean exit, not a crash
    assert "Traceback" not in result.output
    line = _one_error_line(result.output)
    assert names in line, line
    assert not (root / "out").exists(), f"{argv} left {root / 'out'} behind"
    assert _snapshot(root, skip) == before, f"{argv} wrote into {root}"
    return line


# (command, argument kind, argv with {placeholders} under the fixture root, what the error line must name)
SWEEP = [
    ("synth", "wrong kind", "synth {root}/file.txt", "is a file"),
    ("synth", "wrong kind", "synth {root}/raw", "--force"),
    ("synth", "unknown name", "synth {out} --styles nobody", "--styles"),
    ("synth", "bad number", "synth {out} --speakers 0", "--speakers"),
    ("synth", "bad number", "synth {out} --minutes 0", "--minutes"),
    ("synth", "bad number", "synth {out} --coupling 2", "--coupling"),
    ("synth", "bad number", "synth {out} --styles corden --speakers 2", "--styles"),
    ("ingest", "missing path", "ingest {root}/nowhere {out}", "RAW"),
    ("ingest", "wrong kind", "ingest {root}/empty {out}", "no interval table"),
    ("ingest", "wrong kind", "ingest {root}/corpus {out}", "no interval table"),
    ("ingest", "wrong kind", "ingest {root}/raw {root}/raw", "raw corpus itself"),
    ("ingest", "wrong kind", "ingest {root}/raw {root}/stuff", "no pats corpus"),
    ("ingest", "wrong kind", "ingest {root}/raw {root}/file.txt", "is a file"),
    ("ingest", "unknown name", "ingest {root}/raw {out} --resample nosuch", "--resample"),
    ("ingest", "unknown name", "ingest {root}/raw {out} --executor nosuch", "--executor"),
    ("ingest", "bad number", "ingest {root}/raw {out} --jobs 0", "--jobs"),
    ("ingest", "bad number", "ingest {root}/raw {out} --min-detected 2", "--min-detected"),
    ("ingest", "bad number", "ingest {root}/raw {out} --shard-hours 0", "--shard-hours"),
    ("ingest", "bad number", "ingest {root}/raw {out} --fps 0", "--fps"),
    ("split", "missing path", "split {root}/nowhere", "CORPUS"),
    ("split", "wrong kind", "split {root}/empty", "not a pats corpus"),
    ("split", "wrong kind", "split {root}/raw", "not a pats corpus"),
    ("split", "wrong kind", "split {root}/corpus --by file --file {root}/file.txt", "interval_id"),
    ("split", "missing path", "split {root}/corpus --by file --file {root}/nowhere.csv", "--file"),
    ("split", "unknown name", "split {root}/corpus --speakers nobody", "nobody"),
    ("split", "unknown name", "split {root}/corpus --by nosuch", "--by"),
    ("split", "bad number", "split {root}/corpus --by ratio --ratios 0.9,0.5", "ratios"),
    ("split", "bad number", "split {root}/corpus --by ratio --ratios x", "--ratios"),
    ("split", "bad number", "split {root}/corpus --seed 3", "--seed"),
    ("info", "missing path", "info {root}/nowhere", "CORPUS"),
    ("info", "wrong kind", "info {root}/raw", "not a pats corpus"),
    ("info", "wrong kind", "info {root}/raw --card", "not a pats corpus"),
    ("validate", "missing path", "validate {root}/nowhere", "CORPUS"),
    ("validate", "wrong kind", "validate {root}/empty", "not a pats corpus"),
    ("import", "missing path", "import {root}/nowhere {out}", "PATS_DIR"),
    ("import", "wrong kind", "import {root}/empty {out}", "not a PATS release"),
    ("import", "wrong kind", "import {root}/corpus {out}", "a pats corpus, not a PATS release"),
    ("import", "wrong kind", "import {root}/release {root}/stuff", "OUT"),
    ("import", "wrong kind", "import {root}/release {root}/release", "OUT"),
    ("import", "unknown name", "import {root}/release {out} --speakers nobody", "nobody"),
    ("export", "missing path", "export {root}/nowhere {out}", "CORPUS"),
    ("export", "wrong kind", "export {root}/empty {out}", "not a pats corpus"),
    ("export", "wrong kind", "export {root}/corpus {root}/corpus", "OUT"),
    ("export", "wrong kind", "export {root}/corpus {root}/stuff", "OUT"),
    ("export", "unknown name", "export {root}/corpus {out} --speakers nobody", "nobody"),
    ("export", "unknown name", "export {root}/corpus {out} --layout nosuch", "--layout"),
    ("export", "wrong kind", "export {root}/corpus {root}/stuff --layout parquet", "OUT"),
    ("export", "wrong kind", "export {root}/corpus {root}/corpus --layout parquet", "OUT"),
    ("export", "wrong kind", "export {root}/corpus {out} --keys pose/data", "--layout parquet"),
    ("export", "unknown name", "export {root}/corpus {out} --layout parquet --speakers nobody", "nobody"),
    ("export", "unknown name", "export {root}/corpus {out} --layout parquet --keys pose/nosuch", "--keys"),
    ("export", "unknown name", "export {root}/corpus {out} --layout parquet --keys text/bert", "text/bert"),
    ("bench", "missing path", "bench --corpus {root}/nowhere --speakers corden --out {out}", "--corpus"),
    (
        "bench",
        "missing path",
        "bench --corpus {root}/corpus --speakers corden --truth {root}/no.h5 --out {out}",
        "--truth",
    ),
    ("bench", "wrong kind", "bench --corpus {root}/raw --speakers corden --out {out}", "not a pats corpus"),
    (
        "bench",
        "wrong kind",
        "bench --corpus {root}/corpus --speakers corden --truth {root}/file.txt --out {out}",
        "not an HDF5 file",
    ),
    ("bench", "wrong kind", "bench --corpus {root}/corpus --speakers corden --out {root}/file.txt", "--out"),
    ("bench", "unknown name", "bench --corpus {root}/corpus --speakers nobody --out {out}", "nobody"),
    ("bench", "unknown name", "bench --corpus {root}/corpus --speakers corden,corden --out {out}", "corden"),
    ("bench", "unknown name", "bench --corpus {root}/corpus --speakers corden --model nosuch --out {out}", "--model"),
    (
        "bench",
        "unknown name",
        "bench --corpus {root}/corpus --speakers corden --device gpu --out {out}",
        "cpu, cuda, cuda:N",
    ),
    ("bench", "unknown name", "bench --corpus {root}/corpus --speakers corden --select nosuch --out {out}", "--select"),
    ("bench", "unknown name", "bench --corpus {root}/corpus --suite table1 --models nosuch --out {out}", "--models"),
    ("bench", "unknown name", "bench --corpus {root}/corpus --suite table9 --out {out}", "--suite"),
    ("bench", "unknown name", "bench --corpus {root}/corpus --speakers corden --models s2g --out {out}", "--models"),
    (
        "bench",
        "unknown name",
        "bench --corpus {root}/corpus --speakers corden --protocol official --select pck --out {out}",
        "spatialNorm",
    ),
    ("bench", "bad number", "bench --corpus {root}/corpus --speakers corden --steps 0 --out {out}", "--steps"),
    ("bench", "bad number", "bench --corpus {root}/corpus --speakers corden --seeds -1 --out {out}", "--seeds"),
    ("bench", "bad number", "bench --corpus {root}/corpus --speakers corden --seeds a --out {out}", "--seeds"),
    ("bench", "bad number", "bench --corpus {root}/corpus --speakers corden --lr 0 --out {out}", "--lr"),
    (
        "bench",
        "bad number",
        "bench --corpus {root}/corpus --speakers corden --eval-every 0 --out {out}",
        "--eval-every",
    ),
    (
        "bench",
        "bad number",
        "bench --corpus {root}/corpus --speakers corden --permutations 0 --out {out}",
        "--permutations",
    ),
    (
        "bench",
        "bad number",
        "bench --corpus {root}/corpus --speakers corden --batch-size 100000 --out {out}",
        "batch_size",
    ),
    ("render", "missing path", "render {root}/nowhere --out {out}", "RUN"),
    ("render", "missing path", "render {root}/broken --corpus {root}/nowhere --out {out}", "--corpus"),
    ("render", "wrong kind", "render {root}/empty --out {out}", "results.json"),
    ("render", "wrong kind", "render {root}/broken --out {out}", "JSON"),
    ("render", "wrong kind", "render {root}/broken --out {root}/file.txt", "--out"),
    ("render", "bad number", "render {root}/broken --windows 0 --out {out}", "--windows"),
]


@pytest.mark.parametrize(
    "command, kind, argv, names", SWEEP, ids=[f"{c}-{k}-{i}" for i, (c, k, _, _) in enumerate(SWEEP)]
)
def test_every_bad_argument_is_one_line_naming_it_and_leaves_nothing(work, command, kind, argv, names):
    args = [a.format(root=work, out=work / "out") for a in argv.split()]
    # an accepted speaker set may cache its normalisation statistics with the corpus before a later refusal
    skip = ("corpus/stats",) if "batch-size" in argv else ()
    _refused(work, args, names, skip)


def test_every_command_is_in_the_sweep_with_a_missing_path_or_wrong_folder():
    kinds = {}
    for command, kind, _, _ in SWEEP:
        kinds.setdefault(command, set()).add(kind)
    assert set(kinds) == set(main.commands)
    assert all(k & {"missing path", "wrong kind"} for k in kinds.values())


def test_a_bad_progress_interval_is_refused_before_the_command(work):
    _refused(work, ["info", str(work / "corpus")], "PATS_PROGRESS_SECONDS", env={"PATS_PROGRESS_SECONDS": "soon"})


# ----------------------------------------------------------------------------------- the rows


def test_split_of_a_folder_that_is_not_a_corpus_is_one_line(work):
    line = _refused(work, ["split", str(work / "empty")], "not a pats corpus")
    assert "pats ingest" in line


def test_export_of_a_folder_that_is_not_a_corpus_speaks_of_a_corpus(work):
    line = _refused(work, ["export", str(work / "empty"), str(work / "out")], "not a pats corpus")
    assert "release" not in line


def test_export_parquet_without_pyarrow_is_one_line_with_the_install_command(work):
    # A fresh interpreter in which `import pyarrow` fails from the start, as where it is not installed (pandas,
    # imported in this process with pyarrow, would keep using it).
    code = "import sys; sys.modules['pyarrow'] = None; from pats_cli.main import main; main()"
    before = _snapshot(work)
    result = subprocess.run(
        [sys.executable, "-c", code, "export", str(work / "corpus"), str(work / "out"), "--layout", "parquet"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=Path(__file__).resolve().parents[1],
    )
    assert result.returncode == 1 and "Traceback" not in result.stderr, result.stderr
    assert (
        _one_error_line(result.stdout + result.stderr)
        == "Error: the parquet layout needs pyarrow, which is not installed: pip install 'pats[parquet]'"
    )
    assert not (work / "out").exists() and _snapshot(work) == before


def test_bench_with_an_unknown_speaker_leaves_no_out_folder(work):
    line = _refused(
        work,
        ["bench", "--corpus", str(work / "corpus"), "--speakers", "nobody", "--out", str(work / "out")],
        "'nobody'",
    )
    assert "corden" in line  # the speakers the corpus has


def test_bench_with_an_unknown_device_is_refused_before_anything_is_written(work):
    line = _refused(
        work,
        [
            "bench",
            "--corpus",
            str(work / "corpus"),
            "--speakers",
            "corden",
            "--device",
            "gpu",
            "--out",
            str(work / "out"),
        ],
        "--device",
    )
    assert "'gpu'" in line and "cpu, cuda, cuda:N" in line and "ipu" not in line  # not torch's 20 types


def test_bench_on_a_torch_without_cuda_refuses_cuda_in_one_line(work):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this torch has CUDA")
    _refused(
        work,
        [
            "bench",
            "--corpus",
            str(work / "corpus"),
            "--speakers",
            "corden",
            "--device",
            "cuda",
            "--out",
            str(work / "out"),
        ],
        "no CUDA device",
    )


def test_select_pck_prints_and_plots_the_true_dev_pck(work, tmp_path, monkeypatch):
    from pats import render
    from pats.bench import _better, dev_history

    run = tmp_path / "run"
    result = CliRunner().invoke(
        main,
        [
            "bench",
            "--corpus",
            str(work / "corpus"),
            "--speakers",
            "corden",
            "--steps",
            "4",
            "--eval-every",
            "2",
            "--select",
            "pck",
            "--batch-size",
            "8",
            "--permutations",
            "3",
            "--out",
            str(run),
        ],
        env={"PATS_PROGRESS_SECONDS": "0"},
    )
    assert result.exit_code == 0, result.output
    printed = [float(v) for v in re.findall(r"dev PCK (-?[0-9.]+)", result.stderr)]
    assert len(printed) == 2 and all(0 < v <= 1 for v in printed), result.stderr
    state = json.loads((run / "seed0" / "mixstage" / "state.json").read_text())
    assert [h["dev"] for h in state["history"]] == pytest.approx(printed, abs=1e-4)
    assert state["best"] == max(h["dev"] for h in state["history"])  # the highest PCK is kept
    assert _better("pck", 0.3, 0.2) and not _better("l1", 0.3, 0.2)

    plotted = {}
    monkeypatch.setattr(render, "render_video", lambda out, *a, **k: Path(out))
    monkeypatch.setattr(render, "tsne_plot", lambda out, *a, **k: Path(out))
    monkeypatch.setattr(render, "loss_curves", lambda out, curves, **k: plotted.update(curves=curves, **k) or out)
    drawn = CliRunner().invoke(main, ["render", str(run), "--windows", "1"])
    assert drawn.exit_code == 0, drawn.output
    assert plotted["title"] == "dev PCK (higher is better)" and plotted["ylabel"] == "PCK"
    assert [v for _, v in plotted["curves"]["mixstage"]] == pytest.approx(printed, abs=1e-4)

    old = {"history": [{"step": 2, "dev": -0.31}, {"step": 4, "dev": -0.66}], "best": -0.66}  # stored negated
    assert dev_history(old, "pck") == [(2, 0.31), (4, 0.66)]
    assert dev_history({**old, "dev_sign": "true"}, "pck") == [(2, -0.31), (4, -0.66)]
    assert dev_history(old, "l1") == [(2, -0.31), (4, -0.66)]


# ------------------------------------------------------------------------------------------- progress


@pytest.mark.parametrize("command, unit", [("synth", "videos"), ("ingest", "intervals")])
def test_progress_in_a_log_prints_lines_with_count_rate_and_eta(work, tmp_path, command, unit):
    argv = (
        ["synth", str(tmp_path / "out"), "--speakers", "2", "--minutes", "1"]
        if command == "synth"
        else ["ingest", str(work / "raw"), str(tmp_path / "out"), "--jobs", "1"]
    )
    result = CliRunner().invoke(main, argv, env={"PATS_PROGRESS_SECONDS": "0.001"})
    assert result.exit_code == 0, result.output
    lines = result.stderr.splitlines()
    line = rf"{command}: \d+/\d+ {unit} \(\d+%\), [0-9.]+ {unit}/s, ETA \d+s"
    assert len([ln for ln in lines if re.fullmatch(line, ln)]) >= 2, result.stderr
    assert re.fullmatch(rf"{command}: (\d+)/\1 {unit} \(100%\), [0-9.]+ {unit}/s, done in \d+s", lines[-1])
    shutil.rmtree(tmp_path / "out")
    quiet = CliRunner().invoke(main, argv, env={"PATS_PROGRESS_SECONDS": "0"})
    assert quiet.exit_code == 0 and quiet.stderr == ""


def test_progress_lines_come_every_interval_and_count_from_the_first_update(monkeypatch, capsys):
    monkeypatch.setenv("PATS_PROGRESS_SECONDS", "10")
    bar = _Bar("ingest", "intervals")
    now = [100.0]
    bar.clock = lambda: now[0]
    for t, done in [(0, 20), (4, 30), (9, 40), (10, 45), (15, 50), (20, 60), (21, 120)]:
        now[0] = 100.0 + t
        bar(done, 120)  # a resumed run: 20 of 120 were done before
    bar.close()
    assert capsys.readouterr().err.splitlines() == [
        "ingest: 45/120 intervals (38%), 2.5 intervals/s, ETA 30s",
        "ingest: 60/120 intervals (50%), 2 intervals/s, ETA 30s",
        "ingest: 120/120 intervals (100%), 4.76 intervals/s, done in 21s",
    ]


def test_a_suite_reports_the_whole_grid_with_an_eta_in_a_log(monkeypatch, capsys):
    monkeypatch.setenv("PATS_PROGRESS_SECONDS", "3600")  # no periodic line here: only runs starting and ending
    report = _TrainBar()
    grid = {"event": "grid", "suite": "table1", "runs": 3, "total": 300}
    report({**grid, "runs_done": 0, "done": 0, "eta_s": None})
    report({**grid, "runs_done": 0, "done": 50, "eta_s": 500.0})  # within the interval: no line
    report({**grid, "runs_done": 1, "done": 100, "eta_s": 400.0})
    report({**grid, "runs_done": 3, "done": 300, "eta_s": 0.0})
    report.close()
    assert capsys.readouterr().err.splitlines() == [
        "grid table1: 0/3 runs, 0/300 training steps (0%), ETA ?",
        "grid table1: 1/3 runs, 100/300 training steps (33%), ETA 6m40s",
        "grid table1: 3/3 runs, 300/300 training steps (100%), done",
    ]


def test_bench_stages_report_progress_in_a_log(work, tmp_path, monkeypatch, capsys):
    from pats.bench import POSE, _Data, audio_null, train_classifier
    from pats.corpus import Corpus

    monkeypatch.setenv("PATS_PROGRESS_SECONDS", "0.000001")
    events = []
    data = _Data(Corpus(work / "corpus"), ["corden", "lec_cosmic"], 8, progress=events.append)
    assert [e["done"] for e in events if e.get("stage") == "load data"] == [0, 1, 2, 3, 4]
    train_classifier(data, tmp_path / "clf", "cpu", 3, progress=events.append, scale=0.0625)
    shape = data.windows("test")[POSE].shape
    audio_null(lambda audio: np.zeros(shape), data, 0, 3, progress=events.append)
    assert [e["step"] for e in events if e["event"] == "step"] == [1, 2, 3]
    report = _TrainBar()
    for e in events:
        report(e)
    report.close()
    err = capsys.readouterr().err
    assert re.search(r"train classifier: 3/3 steps \(100%\), [0-9.]+ steps/s, done in \d+s", err), err
    assert re.search(r"permutation test: 3/3 re-pairings \(100%\), [0-9.]+ re-pairings/s, done in \d+s", err), err
    assert re.search(r"load data: 4/4 parts \(100%\), [0-9.]+ parts/s, done in \d+s", err), err


def test_an_ingest_that_rejects_every_interval_fails_naming_the_rejects(work, tmp_path):
    out = tmp_path / "none"
    result = CliRunner().invoke(main, ["ingest", str(work / "raw"), str(out), "--pattern", "nosuch_*.json"])
    assert result.exit_code == 1, result.output
    last = result.output.strip().splitlines()[-1]
    assert last == f"Error: no interval of {work / 'raw'} was ingested: every one was rejected ({out}/rejects.csv)"
    rejects = (out / "rejects.csv").read_text().splitlines()
    assert len(rejects) > 1 and all("keypoints_missing" in r for r in rejects[1:])
