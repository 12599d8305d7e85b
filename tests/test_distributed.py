"""Data-parallel `pats bench` (issue 7): two gloo ranks under torchrun against one process with the same
global batch."""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import BENCH_SPEAKERS as SPEAKERS
from helpers import same_weights
from pats.bench import run_bench
from pats.dataset import PATSDataset
from pats.samplers import BalancedBatchSampler

REPO = Path(__file__).resolve().parents[1]
BATCH, EVERY, FIRST, STEPS = 8, 6, 12, 18
# Relative tolerance on the per-step losses. Weights, batches and coin flips are the same; what differs is
# BatchNorm: each rank normalises with the statistics of its 4 windows, one process with those of all 8
# (measured over these 18 steps: loss_rec 0.39 %, loss_g 1.08 %, loss_d 1.97 %; at step 1, weights still
# equal, 0.08 % and 0.31 % for rec and g); float reduction order alone is ~1e-7.
TOL = {"loss_rec": 0.02, "loss_g": 0.05, "loss_d": 0.05}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _torchrun(corpus_dir, out, steps) -> str:
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--nproc_per_node=2",
        f"--master_port={_free_port()}",
        "-m",
        "pats_cli.main",
        "bench",
        "--corpus",
        str(corpus_dir),
        "--speakers",
        ",".join(SPEAKERS),
        "--steps",
        str(steps),
        "--batch-size",
        str(BATCH),
        "--eval-every",
        str(EVERY),
        "--out",
        str(out),
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    done = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-4000:]
    return done.stdout


def _losses(out) -> list[dict]:
    return json.loads((out / "seed0" / "mixstage" / "state.json").read_text())["losses"]


def test_rank_shares_make_up_the_global_batch(bench_corpus):  # noqa: F811
    ds = PATSDataset(bench_corpus, SPEAKERS, split="train", modalities=("pose/normalize",), hop=5)
    one = list(BalancedBatchSampler(ds, BATCH, seed=3))
    shares = [list(BalancedBatchSampler(ds, BATCH, seed=3, num_replicas=2, rank=r)) for r in (0, 1)]
    for batch, a, b in zip(one, *shares):
        assert a == batch[0::2] and b == batch[1::2]
    with pytest.raises(ValueError, match="rank 2 of 2"):
        BalancedBatchSampler(ds, BATCH, num_replicas=2, rank=2)


def test_ranks_draw_the_per_window_noise_one_process_draws():
    import torch

    from pats.models import build

    one = build("munit", preset="cpu", n_speakers=2, seed=0)
    ranks = [build("munit", preset="cpu", n_speakers=2, seed=0) for _ in range(2)]
    for r, m in enumerate(ranks):
        m.replica = (r, 2)
    like = torch.zeros(())
    for _ in range(3):  # MUNIT's random style codes, one per window of a global batch of 6
        codes = one._rand_style(6, like)
        a, b = (m._rand_style(3, like) for m in ranks)
        assert torch.equal(a, codes[0::2]) and torch.equal(b, codes[1::2])  # the windows' positions
        assert not torch.equal(a, b)
        assert torch.equal(ranks[0]._rng.get_state(), ranks[1]._rng.get_state())  # the coin flips stay shared


@pytest.fixture(scope="module")
def single(bench_corpus, ddp):  # noqa: F811
    """One process, the same global batch; it shares the torchrun run's speaker classifier."""
    out = ddp.parent / "single"
    run_bench(
        bench_corpus,
        model="mixstage",
        speakers=SPEAKERS,
        seeds=(0,),
        steps=STEPS,
        batch_size=BATCH,
        eval_every=EVERY,
        out=out,
        classifier_dir=ddp / "classifier",
    )
    return _losses(out)


@pytest.fixture(scope="module")
def ddp(bench_corpus, tmp_path_factory):  # noqa: F811
    """`pats bench` under torchrun, 2 gloo ranks, FIRST steps."""
    out = tmp_path_factory.mktemp("dist") / "ddp"
    stdout = _torchrun(bench_corpus, out, FIRST)
    assert stdout.count("results:") == 1  # rank 0 alone reports
    return out


def _assert_close(losses, ref):
    # every rank took the coin flip one process takes (a rank that differed would have raised)
    assert [x["d_step"] for x in losses] == [x["d_step"] for x in ref[: len(losses)]]
    for got, want in zip(losses, ref):
        for key, tol in TOL.items():
            if key in want:
                assert got[key] == pytest.approx(want[key], rel=tol), (got["step"], key)


def test_torchrun_two_ranks_match_one_process(ddp, single):
    losses = _losses(ddp)
    assert [x["step"] for x in losses] == list(range(1, FIRST + 1))
    assert 0 < sum(x["d_step"] for x in losses) < FIRST  # both kinds of step are compared
    _assert_close(losses, single)
    results = json.loads((ddp / "results.json").read_text())
    assert results["provenance"]["world_size"] == 2 and results["config"]["batch_size"] == BATCH
    assert set(results["runs"]["mixstage"]["seed0"]["per_speaker"]) == set(SPEAKERS)
    assert (ddp / "seed0" / "mixstage" / "best.pt").is_file()


@pytest.fixture(scope="module")
def resumed(bench_corpus, ddp):  # noqa: F811
    """A copy of the FIRST-step run extended to STEPS by a second torchrun."""
    out = ddp.parent / "resumed"
    shutil.copytree(ddp, out)
    _torchrun(bench_corpus, out, STEPS)  # continues from the step-12 checkpoint
    return out


def test_torchrun_resumes_a_distributed_run(ddp, resumed, single):
    losses = _losses(resumed)
    assert losses[:FIRST] == _losses(ddp) and len(losses) == STEPS
    assert json.loads((resumed / "seed0" / "mixstage" / "state.json").read_text())["step"] == STEPS
    _assert_close(losses, single)


@pytest.mark.slow
def test_resumed_distributed_run_equals_an_uninterrupted_one(bench_corpus, resumed, tmp_path):  # noqa: F811
    _torchrun(bench_corpus, tmp_path, STEPS)
    assert _losses(tmp_path) == _losses(resumed)
    same_weights(tmp_path, resumed)
