"""Pictures of a finished run: `render_run` and `read_results`."""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..names import safe_component
from .core import AUDIO, HIGHER_IS_BETTER, POSE, SELECT_NAMES, _Data, _to104
from .training import _generate, dev_history

# ------------------------------------------------------------------------------------------ pictures


def read_results(run_dir: str | os.PathLike) -> dict:
    """The results.json of a finished bench run folder; ValueError naming the folder and what to give instead."""
    run_dir = Path(run_dir)
    path = run_dir / "results.json"
    if not path.is_file():
        if (run_dir / "suite.json").is_file():
            raise ValueError(f"{run_dir}: a suite folder; give one of its runs, <suite out>/<set>/<model>")
        raise ValueError(
            f"{run_dir}: not a finished pats bench run (no results.json); give the --out of a pats bench run"
        )
    try:
        results = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not readable JSON ({exc})") from None
    if not isinstance(results, dict) or "config" not in results or "runs" not in results:
        raise ValueError(f"{path}: not the results of a pats bench run (no config or runs)")
    return results


def render_run(
    run_dir: str | os.PathLike,
    out: str | os.PathLike | None = None,
    corpus: str | os.PathLike | None = None,
    windows: int = 4,
    seed: int = 0,
    run_seed: int = 0,
    audio: str | os.PathLike | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[Path]:
    """Pictures of a finished bench run into ``out`` (default ``<run_dir>/render``): for ``windows`` random
    test windows a video of the ground truth beside the generated gestures (shoulder-normalised pixels,
    root-relative; the masked neck, nose and eyes at the root), the style x content grid of style transfer
    (multi-speaker models: the fraction of outputs classified as the target style), a t-SNE of ground-truth and generated test windows, and the
    dev-score curve of every trained model, and ``report.html``, one page of them all with the run's tables for
    a browser. ``corpus`` overrides the path recorded in results.json. ``audio`` is
    the raw corpus folder that was ingested: each video then carries its window's sound (the corpus holds
    log-mels, not waveforms; ``render.audio_source``); without it the videos are silent. ``progress(done,
    total)`` is called after each video."""
    from .. import render
    from ..alignment import FPS
    from ..corpus import Corpus
    from ..models import checkpoint

    run_dir = Path(run_dir)
    results = read_results(run_dir)
    cfg = results["config"]
    name = safe_component(cfg["model"], "model")  # results.json is input here: its names become file names
    speakers = [safe_component(str(s), "speaker") for s in cfg["speakers"]]
    out = Path(out) if out is not None else run_dir / "render"
    source = Corpus(corpus or cfg["corpus"])
    data = _Data(source, speakers, cfg["batch_size"], cfg.get("protocol", "paper"))
    test = data.windows("test")
    style = test["style"].numpy()
    seed_dir = run_dir / f"seed{run_seed}"
    pred = np.zeros(test[POSE].shape, np.float32)
    if (seed_dir / name).is_dir():  # one multi-speaker model: each window in its own speaker's style
        pred[:] = _generate(
            checkpoint.load(seed_dir / name / "best"), test[AUDIO], test["style"], sizes=data.calls("test")
        )
    else:  # one model per speaker
        for i, spk in enumerate(speakers):
            m = style == i
            if m.any():
                model = checkpoint.load(seed_dir / f"{name}_{spk}" / "best")
                pred[m] = _generate(
                    model, test[AUDIO][m], torch.zeros(int(m.sum()), dtype=torch.long), sizes=data.calls("test", m)
                )
    gt_px, pred_px = _to104(data.pixels(test[POSE].numpy())), _to104(data.pixels(pred))
    written = []
    rng = np.random.default_rng(seed)
    picked = sorted(rng.choice(len(gt_px), size=min(windows, len(gt_px)), replace=False))
    table = data.splits["test"].window_table() if audio is not None else None  # rows in window order
    for k, i in enumerate(picked):
        sound: dict[str, Any] = {}
        if table is not None:
            assert audio is not None  # the table is read for the audio
            found = render.audio_source(source, str(table["interval_id"].iloc[i]), audio)
            if found is not None:
                sound = dict(audio=found[0], audio_offset=found[1] + int(table["start_frame"].iloc[i]) / FPS)
        written.append(
            render.render_video(
                out / f"window{k}_{speakers[style[i]]}.mp4",
                {"ground truth": gt_px[i], name: pred_px[i]},
                speaker=str(cfg["speakers"][style[i]]),
                poster=True,
                **sound,
            )
        )
        if progress is not None:
            progress(k + 1, len(picked))
    transfer = results["runs"][name][f"seed{run_seed}"].get("transfer", {}).get("pairs", {})
    if transfer:
        grid = np.full((len(speakers), len(speakers)), np.nan)
        for pair, value in transfer.items():
            src, tgt = pair.split("->")
            grid[speakers.index(tgt), speakers.index(src)] = value["transfer_acc"]
        # per pair the IS is 1 by construction (every output should be the one target): show the hit rate
        written.append(
            render.heatmap_grid(
                out / "transfer_grid.png",
                grid,
                speakers,
                speakers,
                title=f"{name}: style transfer, fraction classified as the target",
            )
        )
    features = np.concatenate([gt_px, pred_px])[:, ::4].reshape(2 * len(gt_px), -1)
    labels = [f"{speakers[s]} (truth)" for s in style] + [f"{speakers[s]} ({name})" for s in style]
    written.append(render.tsne_plot(out / "tsne.png", features, np.array(labels), seed=seed))
    curves = {}
    for state in sorted(seed_dir.glob("*/state.json")):
        curves[state.parent.name] = dev_history(json.loads(state.read_text(encoding="utf-8")), cfg["select"])
    metric = SELECT_NAMES.get(cfg["select"], cfg["select"])
    better = "higher" if cfg["select"] in HIGHER_IS_BETTER else "lower"
    written.append(
        render.loss_curves(out / "dev_curves.png", curves, title=f"dev {metric} ({better} is better)", ylabel=metric)
    )
    facts = {
        "model": str(cfg["model"]),
        "speakers": ", ".join(map(str, cfg["speakers"])),
        "corpus": str(cfg["corpus"]),
        "preset": str(cfg["preset"]),
        "steps": str(cfg["steps"]),
        "seeds": ", ".join(map(str, cfg["seeds"])),
        "selection": f"dev {metric} ({better} is better)",
        "protocol": str(cfg.get("protocol", "paper")),
        "videos and pictures": f"seed {run_seed}",
    }
    table_md = run_dir / "table.md"
    written.append(
        render.write_report(
            out / "report.html",
            f"pats bench: {name} on {len(speakers)} speaker(s)",
            facts,
            table_md.read_text(encoding="utf-8") if table_md.is_file() else "(no table.md in the run folder)",
            written,
        )
    )
    return written
