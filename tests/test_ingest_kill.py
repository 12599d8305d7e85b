"""kill -9 in the middle of ingest, then resume: the result equals an uninterrupted run."""

import signal
import subprocess
import sys
import time

import h5py

import rawcorpus as rc
from helpers import assert_valid, tree
from pats.ingest import ingest


def test_kill_during_ingest_then_resume_equals_an_uninterrupted_run(tmp_path):
    raw = tmp_path / "raw"
    rows = []
    for v in range(12):
        rc.video(raw, f"v{v}", 12.0, fps=60.0)
        rows += [(f"i{v}x{k}", f"s{v % 3}", "train", f"{4.0 * k}", f"{4.0 * k + 3.9}", f"v{v}") for k in range(3)]
    rc.table(raw, rows, {f"v{v}": 60 for v in range(12)})
    reference = tmp_path / "reference"
    ingest(raw, reference, jobs=1, shard_seconds=4.0)

    out = tmp_path / "out"
    cmd = [
        sys.executable,
        "-m",
        "pats_cli.main",
        "ingest",
        str(raw),
        str(out),
        "--jobs",
        "2",
        "--shard-hours",
        str(4 / 3600),
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while time.time() < deadline and len(list((out / "shards").glob("*.h5"))) < 3:
        time.sleep(0.002)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    written = sorted((out / "shards").glob("*.h5"))
    assert 3 <= len(written) < 36 and not (out / "manifest.csv").exists(), "the run was not killed mid-way"
    for path in written:  # whatever is under a final name is complete and readable
        with h5py.File(path, "r") as f:
            assert "index.json" in f
    result = subprocess.run(cmd, capture_output=True, text=True, check=True)
    assert "already complete (resumed)" in result.stdout
    assert tree(out) == tree(reference)
    assert_valid(out)
