"""A dataset card of a corpus: Markdown with YAML front matter, after the Hugging Face dataset-card and
lhotse conventions (speakers, per-split totals, rejections, provenance digests, format, licence,
citation). The citation texts live here; README.md quotes them verbatim (a test checks)."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING

import h5py

from . import __version__, shards
from .corpus import split_digest
from .rejects import CODES
from .shards import SPLITS

if TYPE_CHECKING:
    import pandas as pd

    from .corpus import Corpus

#: The paper that introduced PATS and Mix-StAGE.
PATS_BIBTEX = """@inproceedings{ahuja2020style,
  title     = {Style Transfer for Co-Speech Gesture Animation: A Multi-Speaker Conditional-Mixture Approach},
  author    = {Ahuja, Chaitanya and Lee, Dong Won and Nakano, Yukiko I. and Morency, Louis-Philippe},
  booktitle = {European Conference on Computer Vision (ECCV)},
  year      = {2020}
}"""
#: This toolkit, as software.
TOOLKIT_BIBTEX = """@software{pats_toolkit,
  title = {pats: a toolkit for co-speech gesture research on PATS},
  year  = {2026},
  note  = {MIT licence; see LICENSE}
}"""
#: The licence of the released PATS corpus (chahuja/pats README), as a Hugging Face licence id, name and link.
PATS_LICENSE = (
    "cc-by-nc-2.0",
    "Creative Commons Attribution-NonCommercial 2.0 Generic",
    "https://creativecommons.org/licenses/by-nc/2.0/",
)
_TAGS = (
    "co-speech-gesture",
    "gesture-generation",
    "pose",
    "openpose",
    "motion",
    "audio",
    "log-mel",
    "speech",
    "style-transfer",
    "multimodal",
    "pats",
)
_SIZES = (
    (1e3, "n<1K"),
    (1e4, "1K<n<10K"),
    (1e5, "10K<n<100K"),
    (1e6, "100K<n<1M"),
    (1e7, "1M<n<10M"),
    (1e8, "10M<n<100M"),
    (1e9, "100M<n<1B"),
    (1e10, "1B<n<10B"),
    (1e11, "10B<n<100B"),
    (1e12, "100B<n<1T"),
)


def size_category(n: int) -> str:
    """The Hugging Face `size_categories` value for n examples."""
    return next((label for limit, label in _SIZES if n < limit), "n>1T")


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600:d}:{s % 3600 // 60:02d}:{s % 60:02d}"


def _row(cells: Iterable[object]) -> str:
    return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"


def _table(header: Sequence[object], rows: Iterable[Iterable[object]]) -> list[str]:
    return [_row(header), _row(["---"] * len(header)), *(_row(r) for r in rows)]


def _split_names(ok: pd.DataFrame) -> list[str]:
    """train, dev, test, then any other split value the manifest holds (an empty one: no split)."""
    return list(SPLITS) + sorted(set(ok["split"]) - set(SPLITS))


def _label(split: str) -> str:
    return split if split else "(no split)"


def _shard_digests(corpus: Corpus) -> list[tuple[str, str]]:
    """(shard, plan_digest) of every shard the manifest names, read from the shards' root attributes."""
    out = []
    for name in sorted(set(corpus.manifest["shard"]) - {""}):
        try:
            with h5py.File(corpus.path / shards.SHARDS_DIR / name, "r") as h5:
                value = h5.attrs.get("plan_digest", "")
        except OSError:
            value = "(unreadable)"
        out.append((name, value.decode() if isinstance(value, bytes) else str(value)))
    return out


def _digest(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _front_matter(
    n: int, license: tuple[str, str, str] | None, language: tuple[str, ...], pretty_name: str
) -> list[str]:
    q = json.dumps  # a JSON string is a YAML string: quoting never breaks the YAML
    lines = ["---"]
    lines.append(f"license: {'unknown' if license is None else license[0]}")
    if license is not None and license[0] == "other":
        lines += ["license_name: " + q(license[1]), "license_link: " + q(license[2])]
    lines += [
        "task_categories:",
        "- other",
        "language:",
        *(f"- {lang}" for lang in language),
        "size_categories:",
        f"- {q(size_category(n))}",
        f"pretty_name: {q(pretty_name)}",
        "tags:",
        *(f"- {t}" for t in _TAGS),
        "---",
    ]
    return lines


def dataset_card(
    corpus: Corpus, license: tuple[str, str, str] | None = None, language: tuple[str, ...] = ("en",)
) -> str:
    """The Markdown dataset card of a corpus (YAML front matter, then summary, speakers, splits, rejections,
    provenance, format, licence and citation). `license`: (Hugging Face id, name, link); by default the PATS
    licence for an import of the release, else `unknown` (that of the recordings the corpus was made from)."""
    info, m = corpus.info, corpus.manifest
    ok = m[m["status"] != "rejected"]
    imported = info.get("source") == "pats-release"
    if license is None and imported:
        license = PATS_LICENSE
    pretty = "PATS (Pose-Audio-Transcript-Style)" if imported else f"{corpus.path.resolve().name} (PATS format)"
    hours = ok["duration"].sum() / 3600
    speakers = sorted(set(ok["speaker"]))
    splits = _split_names(ok)
    lines = _front_matter(len(ok), license, tuple(language), pretty)
    source = (
        "imported from the released PATS corpus (`pats import`)"
        if imported
        else f"ingested by `pats ingest` from the interval table `{info.get('source_table', 'intervals.csv')}` "
        "with its OpenPose keypoints, audio and word timings"
    )
    lines += [
        "",
        f"# Dataset card: {pretty}",
        "",
        "## Summary",
        "",
        f"Co-speech gesture data in the PATS representation (Ahuja et al., ECCV 2020): 52-joint 2-D "
        f"upper-body pose at 15 fps (absolute and shoulder-normalised, with OpenPose confidences), aligned "
        f"with log-mel spectrograms, silence flags and word timings; {source}. "
        f"{len(ok)} usable intervals ({hours:.2f} h, {int(ok['n_frames'].sum())} pose frames) of "
        f"{len(speakers)} speaker(s), {int((ok['status'] == 'partial').sum())} of them with a modality "
        f"missing; {int((m['status'] == 'rejected').sum())} row(s) of the interval table rejected. "
        "Read it with `pats.Corpus` or `pats.PATSDataset`; `pats export CORPUS OUT --layout parquet` writes "
        'one Parquet file per split for `datasets.load_dataset("parquet", ...)`. The formats: DATASET.md '
        "of the pats toolkit.",
    ]

    lines += ["", "## Speakers", ""]
    header = ["speaker", "intervals", *(f"{_label(s)} h" for s in splits), "pose frames"]
    rows = []
    for spk in speakers:
        own = ok[ok["speaker"] == spk]
        rows.append(
            [
                spk,
                len(own),
                *(f"{own.loc[own['split'] == s, 'duration'].sum() / 3600:.3f}" for s in splits),
                int(own["n_frames"].sum()),
            ]
        )
    lines += _table(header, rows) if rows else ["No usable intervals."]

    lines += ["", "## Splits", ""]
    rows = []
    for s in splits:
        part = ok[ok["split"] == s]
        d = part["duration"]
        stats = [f"{d.mean():.2f}", f"{d.min():.2f}", f"{d.median():.2f}", f"{d.max():.2f}"] if len(part) else ["-"] * 4
        rows.append(
            [
                _label(s),
                len(part),
                part["speaker"].nunique(),
                _hms(d.sum()),
                f"{d.sum() / 3600:.3f}",
                *stats,
                int(part["n_frames"].sum()),
                int((part["status"] == "partial").sum()),
            ]
        )
    total = ok["duration"]
    rows.append(
        [
            "**total**",
            len(ok),
            len(speakers),
            _hms(total.sum()),
            f"{hours:.3f}",
            *(
                [f"{total.mean():.2f}", f"{total.min():.2f}", f"{total.median():.2f}", f"{total.max():.2f}"]
                if len(ok)
                else ["-"] * 4
            ),
            int(ok["n_frames"].sum()),
            int((ok["status"] == "partial").sum()),
        ]
    )
    lines += _table(
        [
            "split",
            "intervals",
            "speakers",
            "duration",
            "hours",
            "mean s",
            "min s",
            "median s",
            "max s",
            "pose frames",
            "modality missing",
        ],
        rows,
    )
    split = info.get("split") or {}
    if not split.get("by"):
        how = "the interval table's predefined `dataset` column (no `pats split` recorded)"
    else:
        how = f"`pats split --by {split['by']}`"
        if split["by"] == "ratio":
            how += f" (seed {split.get('seed')}, ratios {','.join(map(str, split.get('ratios') or []))})"
        if split.get("file"):
            how += f" (file {split['file']})"
    lines += ["", f"Splits from {how}" + ("; no video is in two splits." if split.get("by") == "ratio" else ".")]

    rejects = corpus.rejects
    lines += ["", "## Rejections", ""]
    if len(rejects):
        counts = rejects.groupby(["code", "action"]).size().reset_index(name="n")
        lines += _table(
            ["code", "action", "rejections", "meaning"],
            [[f"`{r.code}`", r.action, int(r.n), CODES.get(r.code, "")] for r in counts.itertuples()],
        )
        lines += ["", f"{len(rejects)} rejection(s) in `rejects.csv` (one line each, with its file and reason)."]
    else:
        lines.append("None: every row of the interval table was ingested whole.")

    lines += ["", "## Provenance", ""]
    recorded, now = split.get("digest"), split_digest(m)
    split_cell = f"`{now}`" + (
        ""
        if recorded in (None, now)
        else f" (corpus.json records `{recorded}`: the manifest changed since the split was made)"
    )
    params = info.get("params", {})
    plans = _shard_digests(corpus)
    plan_text = "".join(f"{name}\t{digest}\n" for name, digest in plans)
    rows = [
        ["format", f"`{info.get('format', '')}`, schema version {info.get('schema_version', '')}"],
        ["made by", f"pats {info.get('pats_version', '')} (card by pats {__version__})"],
        ["source", "PATS release (`pats import`)" if imported else f"`{info.get('source_table', '')}`"],
        ["split digest (interval_id, split pairs)", split_cell],
        ["vocabulary digest", f"`{info.get('vocab_digest', '')}`"],
        ["feature parameters digest", f"`{_digest(json.dumps(params, sort_keys=True, default=str))}`"],
        ["shard plan digests", f"{len(plans)} shard(s), combined `{_digest(plan_text)}`"],
    ]
    settings = params.get("settings")
    if settings:
        rows.append(["settings", ", ".join(f"`{k}={v}`" for k, v in sorted(settings.items()))])
    if params.get("dtypes") or info.get("dtypes"):
        rows.append(["dtypes", str(params.get("dtypes") or json.dumps(info.get("dtypes"), sort_keys=True))])
    lines += _table(["what", "value"], rows)
    if plans:
        lines += [
            "",
            "<details><summary>plan digest of each shard</summary>",
            "",
            *_table(["shard", "plan_digest"], [[n, f"`{d}`"] for n, d in plans]),
            "",
            "</details>",
        ]

    lines += [
        "",
        "## Format",
        "",
        f"A pats corpus, format `{info.get('format', 'pats-corpus')}` version {info.get('schema_version', '')}: "
        "`manifest.csv` (one row per interval-table row), `rejects.csv`, `vocab.txt`, `corpus.json` and HDF5 "
        "shards holding these arrays (T: pose frames at 15 fps; A400: 100 Hz frames; A512: sr/512 Hz frames; "
        "W: words):",
        "",
    ]
    rows = []
    for key, (group, shape, _, _) in shards.KEYS.items():
        held = int((ok[f"{group}_length"] > 0).sum())
        if group in shards.OPTIONAL_GROUPS and not held:
            continue
        first = {"pose": "T", "log_mel_400": "A400", "log_mel_512": "A512", "words": "W"}.get(group, "T")
        dtype = "string" if key == "text/words/word" else str(corpus.dtype(key))
        rows.append(
            [f"`{key}`", "(" + ", ".join([first, *map(str, shape)]) + (",)" if not shape else ")"), dtype, held]
        )
    lines += _table(["key", "shape", "dtype", "intervals with rows"], rows)

    lines += ["", "## Licence", ""]
    if license is None:
        lines.append(
            "The arrays derive from the recordings the corpus was made from, and carry their licence; "
            "set the front matter's `license` to it before publishing. The released PATS corpus is "
            f"licensed {PATS_LICENSE[1]} ({PATS_LICENSE[0]}, {PATS_LICENSE[2]}); the pats toolkit is MIT."
        )
    else:
        lines.append(f"{license[1]} (`{license[0]}`, {license[2]}). The pats toolkit that wrote it is MIT.")
    lines += [
        "",
        "## Citation",
        "",
        "If you use PATS or Mix-StAGE, cite the paper:",
        "",
        "```bibtex",
        PATS_BIBTEX,
        "```",
        "",
        "and, if you use the pats toolkit, cite it as software:",
        "",
        "```bibtex",
        TOOLKIT_BIBTEX,
        "```",
        "",
    ]
    return "\n".join(lines)


__all__ = ["dataset_card", "size_category", "PATS_BIBTEX", "TOOLKIT_BIBTEX", "PATS_LICENSE"]
