"""Ingest: a raw corpus into HDF5 shards plus a manifest, in parallel, resumable, deterministic."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import pandas as pd

from . import __version__, alignment, audio, executors, pose, shards, transcripts
from .corpus import read_manifest, split_digest
from .extract import Extracted, Settings, extract, prepare, read_words
from .raw import RawCorpus, Task, video_key
from .rejects import Reject
from .rejects import table as rejects_table
from .vocab import Vocabulary

if TYPE_CHECKING:
    from concurrent.futures import Executor

    from distributed import Client

#: Intervals of one speaker are packed into shards of about this many seconds: the 251 h of PATS make ~300 files.
SHARD_SECONDS = 3600.0


#: The resamplers to 16 kHz that Settings.resample takes (soxr's qualities, librosa's res_type values), each
#: with the package it needs beyond the install, if any.
RESAMPLERS = {
    "soxr_vhq": None,
    "soxr_hq": None,
    "soxr_mq": None,
    "soxr_lq": None,
    "soxr_qq": None,
    "fft": None,
    "scipy": None,
    "polyphase": None,
    "kaiser_best": "resampy",
    "kaiser_fast": "resampy",
    "linear": "samplerate",
    "zero_order_hold": "samplerate",
    "sinc_best": "samplerate",
    "sinc_medium": "samplerate",
    "sinc_fastest": "samplerate",
}


class IngestError(RuntimeError):
    """Ingest stopped: a rejection under --strict, a bad argument, or an output folder that cannot be written."""


def check_resample(name: str) -> str:
    """``name`` if it is a resampler that can run here; IngestError naming the choices or the missing package."""
    if name not in RESAMPLERS:
        raise IngestError(f"resample {name!r}: give one of {', '.join(RESAMPLERS)}")
    package = RESAMPLERS[name]
    if package is not None and importlib.util.find_spec(package) is None:
        raise IngestError(
            f"resample {name!r} needs the {package!r} package, which is not installed "
            f"(pip install {package}); the default 'soxr_hq' needs nothing extra"
        )
    return name


def check_out(raw: Path, out: Path) -> None:
    """IngestError where ``out`` cannot take the corpus: RAW itself, or a folder holding files but no corpus."""
    if out.exists() and out.resolve() == raw.resolve():
        raise IngestError(f"{out}: OUT is the raw corpus itself; give a new folder for the corpus")
    if (
        out.is_dir()
        and any(out.iterdir())
        and not ((out / shards.SHARDS_DIR).is_dir() or (out / shards.CORPUS_JSON).is_file())
    ):
        raise IngestError(
            f"{out}: holds files but no pats corpus; give a new or empty folder, or the corpus "
            "of an interrupted run to resume it"
        )


@dataclass
class Summary:
    """What an ingest run did; every row of the input table is in exactly one of ok, partial, rejected."""

    rows: int = 0
    ok: int = 0
    partial: int = 0
    rejected: int = 0
    frames: int = 0
    audio_seconds: float = 0.0
    shards_written: int = 0
    shards_reused: int = 0
    seconds: float = 0.0
    rejects: list[Reject] = field(default_factory=list)

    def count(self, manifest: pd.DataFrame, rejects: list[Reject], t0: float) -> None:
        """Fill the counts from the finished manifest, and the time since t0 (perf_counter)."""
        counts = manifest["status"].value_counts()
        self.ok, self.partial, self.rejected = (int(counts.get(k, 0)) for k in ("ok", "partial", "rejected"))
        self.frames = int(manifest["n_frames"].fillna(0).sum())
        self.audio_seconds = float(manifest.loc[manifest["log_mel_400_length"] > 0, "duration"].sum())
        self.rejects = rejects
        self.seconds = time.perf_counter() - t0

    def lines(self) -> list[str]:
        """The closing summary, for people."""
        return [
            f"rows in the interval table: {self.rows}",
            f"intervals ingested: {self.ok + self.partial} ({self.ok} complete, {self.partial} with a modality missing)",
            f"rejected: {self.rejected} intervals or rows; {len(self.rejects)} rejection(s) in rejects.csv",
            f"pose frames: {self.frames} ({self.frames / 15 / 3600:.2f} h at 15 fps); audio: {self.audio_seconds / 3600:.2f} h",
            f"shards: {self.shards_written} written, {self.shards_reused} already complete (resumed)",
            f"time: {self.seconds:.1f} s",
        ]


def write_corpus_files(
    out: Path, rows: list[dict], rejects: list[Reject], vocab: Vocabulary, info: dict
) -> pd.DataFrame:
    """manifest.csv, rejects.csv, vocab.txt and corpus.json of a finished run, from its shard records.

    An earlier `pats split` assignment (and its provenance) is kept for the intervals still present.
    """
    manifest = shards.manifest_frame(rows)
    previous = out / shards.MANIFEST
    kept_split = previous.is_file()
    if kept_split:
        old = read_manifest(previous)
        kept = dict(zip(old["interval_id"] + "\x00" + old["dataset"], old["split"]))
        keys = manifest["interval_id"].fillna("") + "\x00" + manifest["dataset"].fillna("")
        manifest["split"] = [kept.get(k, s) for k, s in zip(keys, manifest["split"])]
    vocab.save(out / shards.VOCAB)
    shards.write_csv_atomic(rejects_table(rejects), out / shards.REJECTS)
    shards.write_csv_atomic(manifest, out / shards.MANIFEST)
    info = {
        "format": "pats-corpus",
        "schema_version": shards.SCHEMA_VERSION,
        "pats_version": __version__,
        "vocab_digest": vocab.digest(),
        "intervals": int((manifest["status"] != "rejected").sum()),
        **info,
    }
    if kept_split and (out / shards.CORPUS_JSON).is_file():
        earlier = json.loads((out / shards.CORPUS_JSON).read_text(encoding="utf-8")).get("split")
        if earlier:
            info["split"] = dict(earlier, digest=split_digest(manifest))
    shards.write_text_atomic(json.dumps(info, indent=2, sort_keys=True) + "\n", out / shards.CORPUS_JSON)
    return manifest


def feature_params(settings: Settings) -> dict:
    """Everything that determines the arrays: schema, feature parameters and extraction settings."""
    return {
        "schema_version": shards.SCHEMA_VERSION,
        "pose": {"fps": 15, "ref_len": pose.REF_LEN, "layout": "x block then y block; neck absolute"},
        "audio": audio.feature_params(),
        "settings": settings.as_dict(),
    }


def plan_shards(tasks: list[Task], shard_seconds: float = SHARD_SECONDS) -> list[tuple[str, list[Task]]]:
    """Deterministic shard assignment: per speaker, in (video, start) order, about shard_seconds each."""
    ordered = sorted(tasks, key=lambda t: (t.speaker, t.video, t.start, t.row))
    plan: list[tuple[str, list[Task]]] = []
    current: list[Task] = []
    total = 0.0
    for task in ordered:
        if current and (task.speaker != current[0].speaker or total >= shard_seconds):
            plan.append((f"{len(plan):05d}.h5", current))
            current, total = [], 0.0
        current.append(task)
        total += task.duration
    if current:
        plan.append((f"{len(plan):05d}.h5", current))
    return plan


def _digest(obj: object) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:32]


# Worker state, set once per process by the pool initialiser.
_STATE: dict = {}


def _init(raw: str, settings: Settings, words: list[str] | None) -> None:
    _STATE.update(raw=Path(raw), settings=settings, vocab=None if words is None else Vocabulary(words[2:]))


def _work(task: Task) -> Extracted:
    """One interval, finished in the worker: arrays, `text/tokens` from the corpus vocabulary, checksums."""
    result = extract(task, _STATE["raw"], _STATE["settings"])
    arrays = result.arrays
    if "text/words/word" in arrays:
        ids = _STATE["vocab"].ids(arrays["text/words/word"].tolist())
        arrays["text/tokens"] = alignment.frame_tokens(
            ids, arrays["text/words/start_frame"], arrays["text/words/end_frame"], result.record["n_frames"]
        )
    result.record["checksums"] = {key: shards.checksum(a) for key, a in arrays.items()}
    return result


def _words_of(path: str) -> list[str]:
    try:
        return read_words(path).word.tolist()  # cached: a one-job run reuses the last few files read
    except (transcripts.TranscriptError, OSError):
        return []  # reported by the interval that uses it


@contextmanager
def _mapper(
    jobs: int,
    raw: Path,
    settings: Settings,
    vocab: Vocabulary | None = None,
    dask: str | None = None,
    user: Executor | Client | None = None,
) -> Iterator[Callable]:
    """An ordered map: over the caller's executor `user`, or the workers of the dask scheduler `dask`, else
    in this process for one job, else over a pool of `jobs` worker processes."""
    args = (str(raw), settings, None if vocab is None else vocab.words)
    if user is not None:
        with executors.executor_map(user, _init, args) as umap:
            yield umap
        return
    if dask is not None:
        with executors.dask_map(dask, _init, args) as dmap:
            yield dmap
        return
    if jobs <= 1:
        _init(*args)
        yield map
        return
    with executors.process_map(jobs, _init, args) as pmap:
        yield pmap


def _reusable(shard_dir: Path, digests: dict[str, str]) -> dict[str, list[dict]]:
    """Records of the complete shards made from exactly this plan; every other file in the folder is stale."""
    records: dict[str, list[dict]] = {}
    for path in sorted(shard_dir.iterdir()):
        if path.name in digests:
            try:
                attrs, recs = shards.read_shard_index(path)
                if attrs.get("plan_digest") == digests[path.name]:
                    records[path.name] = recs
                    continue
            except (OSError, KeyError, ValueError):
                pass
        if path.is_file():  # a stale or half-written shard of ours; anything else is left alone
            path.unlink()
    return dict(sorted(records.items()))


def ingest(
    raw: str | os.PathLike,
    out: str | os.PathLike,
    jobs: int | None = None,
    strict: bool = False,
    settings: Settings | None = None,
    fps: float | None = None,
    shard_seconds: float = SHARD_SECONDS,
    progress: Callable[[int, int], None] | None = None,
    executor: str | Executor | Client = "local",
) -> Summary:
    """Ingest the raw corpus `raw` into the corpus folder `out`; re-running resumes where a run stopped.

    executor: "local" (`jobs` processes here), "dask://HOST:PORT" (a dask.distributed scheduler whose
    workers see `raw` at the same path), or an executor you made and keep: a `concurrent.futures`
    Executor (threads or processes) or a dask `distributed.Client`, as lhotse takes one (`jobs` is then
    unused). The corpus written is the same with every executor. Raises executors.ExecutorError where the
    executor cannot be used or a worker dies (a local one, or a dask one on every try); the finished
    shards are kept.
    """
    t0 = time.perf_counter()
    settings = settings or Settings()
    jobs = max(1, jobs or len(os.sched_getaffinity(0)))
    user = None if isinstance(executor, str) else executor
    if user is not None:
        executors.check_executor(user)
    # user is None: executor is a str (anything else not an executor is refused by dask_address)
    dask = executors.dask_address(cast(str, executor)) if user is None else None
    if dask is not None:
        executors.check_dask(dask)  # now, not after planning a large corpus
    remote = dask is not None or executors.is_dask_client(user)
    raw, out = (Path(raw).resolve() if remote else Path(raw)), Path(out)  # dask workers have another cwd
    check_resample(settings.resample)
    check_out(raw, out)
    corpus = RawCorpus(raw, settings.pattern, fps)
    tasks, row_rejects = corpus.plan()
    if strict and row_rejects:
        raise IngestError(row_rejects[0].message())
    shard_dir = out / shards.SHARDS_DIR
    try:
        shard_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise IngestError(f"{out}: cannot create the output folder ({exc.strerror})") from None

    files = sorted({str(raw / t.transcript.path) for t in tasks if t.transcript is not None})
    with _mapper(min(jobs, len(files)), raw, settings, dask=dask, user=user) as pmap:
        vocab = Vocabulary.build(w for words in pmap(_words_of, files) for w in words)
    params = feature_params(settings)
    plan = plan_shards(tasks, shard_seconds)
    digests = {name: _digest([params, vocab.digest(), [asdict(t) for t in group]]) for name, group in plan}
    records = _reusable(shard_dir, digests)
    summary = Summary(rows=len(corpus.table), shards_reused=len(records))
    pending = [(name, group) for name, group in plan if name not in records]
    done, total = len(tasks) - sum(len(g) for _, g in pending), len(tasks)
    if progress:
        progress(done, total)
    if pending and dask is None and user is None:
        prepare()  # here, before the workers fork: they inherit it
    with _mapper(jobs, raw, settings, vocab, dask=dask, user=user) as pmap:
        results = pmap(_work, [t for _, group in pending for t in group])
        writer = None
        writing: tuple[str, list[dict], Future] | None = None  # the shard whose bytes go to disk meanwhile

        def written() -> None:
            if writing is not None:
                name, stored, future = writing
                future.result()  # its OSError, if any
                records[name] = stored
                summary.shards_written += 1

        # A thread writes and fsyncs each finished shard while this process receives the next intervals: the
        # workers block on their pipes whenever it does not.
        with ThreadPoolExecutor(1, thread_name_prefix="pats-shard-write") as disk:
            try:
                for name, group in pending:
                    writer = shards.ShardWriter(
                        shard_dir / name, {"plan_digest": digests[name], "params": params, "pats_version": __version__}
                    )
                    stored = []
                    for _ in group:
                        result = next(results)
                        stops = [r for r in result.rejects if r.action != "warning"]  # a warning lost nothing
                        if strict and stops:
                            raise IngestError(stops[0].message())
                        stored.append(writer.add(result.record, result.arrays))
                        done += 1
                        if progress:
                            progress(done, total)
                    image, commit = writer.finish(), writer.commit
                    writer = None
                    written()  # one shard in memory at a time beside the one being built
                    writing = (name, stored, disk.submit(commit, image))
                written()
                writing = None
            except OSError as exc:
                raise IngestError(
                    f"{out}: writing a shard failed ({exc}); finished shards are kept, re-run to resume"
                ) from None
            finally:
                if writer is not None:
                    writer.abort()

    rows: list[dict[str, Any]] = [dict(r, shard=name) for name, recs in records.items() for r in recs]
    for r in row_rejects:
        rec = corpus.table.iloc[r.row]
        rows.append(
            {
                "row": r.row,
                "interval_id": r.interval_id,
                "speaker": rec["speaker"].strip(),
                "video": video_key(rec["video_fn"].strip()),
                "dataset": rec.get("dataset", "").strip(),
                "split": rec.get("dataset", "").strip(),
                "status": "rejected",
                "missing": "pose;audio;text",
                "shard": "",
            }
        )
    all_rejects = sorted(
        row_rejects + [Reject(**d) for rec in rows for d in rec.get("rejects", [])],
        key=lambda r: (r.row, r.modality, r.file),
    )
    try:
        manifest = write_corpus_files(
            out,
            rows,
            all_rejects,
            vocab,
            {"source_table": corpus.table_path.name, "params": params, "shards": [name for name, _ in plan]},
        )
    except OSError as exc:
        raise IngestError(
            f"{out}: writing the manifest failed ({exc}); the shards are kept, re-run to finish"
        ) from None
    summary.count(manifest, all_rejects, t0)
    return summary
