"""The `pats` command: parsing, progress and messages; the work is done by the library."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar, cast

import click

from pats import __version__
from pats.registry import (
    EXPORT_LAYOUTS,
    GENERATORS,
    PRESET_SCALES,
    PROTOCOLS,
    SELECT_KEYS,
    SPEECH_SOURCES,
    SPLIT_METHODS,
)
from pats.suites import SUITES

if TYPE_CHECKING:
    from click._termui_impl import ProgressBar

    from pats.corpus import Corpus

_T = TypeVar("_T")

#: Seconds between progress lines where stderr is not a terminal (a log file, a pipe); 0 turns them off.
PROGRESS_ENV = "PATS_PROGRESS_SECONDS"
PROGRESS_SECONDS = 10.0


def _progress_seconds() -> float:
    """The interval of progress lines from $PATS_PROGRESS_SECONDS (default 10); UsageError on a bad value."""
    text = os.environ.get(PROGRESS_ENV, "").strip()
    if not text:
        return PROGRESS_SECONDS
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value >= 0 or value == float("inf"):
        raise click.UsageError(
            f"{PROGRESS_ENV}={text!r}: give the seconds between progress lines, a number >= 0 (0: none)"
        )
    return value


def _duration(seconds: float) -> str:
    """A duration as 42s, 3m05s or 2h07m."""
    s = int(round(seconds))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{s % 3600 // 60:02d}m"


def _isatty(stream: Any) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


class _Bar:
    """Progress of one stage driven by (done, total) callbacks: click's bar on a terminal; elsewhere (a log
    file, a pipe) a line with the count, rate and ETA every $PATS_PROGRESS_SECONDS seconds, and one at the
    end of a stage that lasted that long."""

    bar: ProgressBar[int] | None
    total: int | None
    start: float | None
    first: int | None
    last: float | None

    def __init__(self, label: str, unit: str = "") -> None:
        self.label, self.unit, self.bar, self.done, self.total = label, unit, None, 0, None
        self.tty = _isatty(sys.stderr)
        self.every = _progress_seconds()
        self.clock = time.monotonic
        self.start = self.first = self.last = None

    def __call__(self, done: int, total: int) -> None:
        if self.tty:
            if self.bar is None:
                self.bar = click.progressbar(
                    length=total, label=self.label, file=sys.stderr, show_pos=True, show_eta=True
                )
                self.bar.__enter__()
            self.bar.update(done - self.done)
            self.done = done
            return
        now = self.clock()
        if self.start is None:  # rates count from here: a resumed stage starts part done
            self.start, self.first, self.last = now, done, now
        assert self.last is not None  # set with self.start
        self.done, self.total = done, total
        if done >= total and done == self.first:  # nothing left to do: a finished stage resumed
            return
        # a line every `every` seconds, and a closing one for a stage that lasted that long: a stage over
        # sooner prints nothing (one line of error, not a progress line before it, for a command refused)
        if self.every > 0 and (now - self.last >= self.every or (done >= total and now - self.start >= self.every)):
            self.last = now
            click.echo(self.line(now), err=True)

    def line(self, now: float) -> str:
        """The progress line at time ``now``: label, count, share, rate and ETA (or the time taken, at the end)."""
        unit = f" {self.unit}" if self.unit else ""
        assert self.start is not None and self.first is not None and self.total is not None  # set by a call
        elapsed = now - self.start
        rate = (self.done - self.first) / elapsed if elapsed > 0 else 0.0
        share = f" ({100 * self.done / self.total:.0f}%)" if self.total else ""
        speed = (f"{rate:.0f}" if rate >= 100 else f"{rate:.3g}" if rate > 0 else "?") + f"{unit}/s"
        if self.done >= self.total:
            tail = f"done in {_duration(elapsed)}"
        else:
            tail = f"ETA {_duration((self.total - self.done) / rate)}" if rate > 0 else "ETA ?"
        return f"{self.label}: {self.done}/{self.total}{unit}{share}, {speed}, {tail}"

    def close(self) -> None:
        if self.bar is not None:
            self.bar.__exit__(None, None, None)


def _given(name: str) -> bool:
    """Whether the current command's parameter ``name`` was given (command line or environment), not defaulted."""
    source = click.get_current_context().get_parameter_source(name)
    return source in (click.core.ParameterSource.COMMANDLINE, click.core.ParameterSource.ENVIRONMENT)


def _check_out(source: str, out: str, marks: tuple[str, ...], what: str) -> None:
    """Refuse an OUT that is the input folder, or that holds files but none of ``marks`` (``what`` a re-run
    writes over), before anything is written."""
    src, dst = Path(source), Path(out)
    if dst.exists() and dst.resolve() == src.resolve():
        raise click.BadParameter(f"{out} is the input folder too; give a new folder", param_hint="OUT")
    if dst.is_dir() and any(dst.iterdir()) and not any((dst / m).exists() for m in marks):
        raise click.BadParameter(f"{out} holds files but not {what}; give a new or empty folder", param_hint="OUT")


def _items(text: str) -> list[str]:
    """The items of a comma-separated list, stripped (every list option is parsed through here)."""
    return [x.strip() for x in text.split(",")]


def _names(text: str | None) -> list[str] | None:
    """A comma-separated list of names (empty items dropped), or None for none given."""
    return [n for n in _items(text) if n] if text else None


def _run(label: str, unit: str, fn: Callable[..., _T], errors: tuple[type[Exception], ...], **kwargs: Any) -> _T:
    """Call a library function with progress (:class:`_Bar`); its expected errors become clean messages."""
    bar = _Bar(label, unit)
    try:
        return fn(progress=bar, **kwargs)
    except errors as exc:
        raise click.ClickException(str(exc)) from None
    finally:
        bar.close()


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="pats")
def main() -> None:
    """Co-speech gesture research on PATS: ingest OpenPose, audio and transcripts; split; import and export
    the released layout. Load windows in Python with `from pats import PATSDataset`.

    \b
    Example, end to end on a generated corpus:
      pats synth raw/ --speakers 4 --minutes 10
      pats ingest raw/ corpus/
      pats split corpus/ --by ratio --seed 0
      pats info corpus/

    Progress goes to stderr: a bar on a terminal; in a log file or a pipe a line with the count, rate and
    ETA every 10 seconds and one when a stage that long ends (PATS_PROGRESS_SECONDS=N sets the interval,
    0 turns the lines off).
    """
    _progress_seconds()  # a bad value is refused before any command starts


def _executor(ctx: click.Context, param: click.Parameter, value: str) -> str:
    """Reject a bad --executor before any work, with the library's message."""
    from pats.executors import ExecutorError, dask_address

    try:
        dask_address(value)
    except ExecutorError as exc:
        raise click.BadParameter(str(exc)) from None
    return value


def _resample(ctx: click.Context, param: click.Parameter, value: str) -> str:
    """Reject an unknown --resample, or one whose package is missing, before any work."""
    from pats.ingest import IngestError, check_resample

    try:
        return check_resample(value)
    except IngestError as exc:
        raise click.BadParameter(str(exc)) from None


@main.command()
@click.argument("raw", type=click.Path(exists=True, file_okay=False))
@click.argument("out", type=click.Path(file_okay=False))
@click.option("--jobs", "-j", type=click.IntRange(min=1), default=None, help="Worker processes [default: all cores].")
@click.option(
    "--executor",
    default="local",
    show_default=True,
    callback=_executor,
    help="Where the per-interval jobs run: 'local' (--jobs processes), or the workers of a "
    "dask.distributed scheduler, e.g. dask://10.0.0.5:8786 (--jobs is then unused). The workers "
    "must see RAW at the same path (a shared filesystem); the corpus written is the same.",
)
@click.option(
    "--strict", is_flag=True, help="Stop with a non-zero exit at the first rejection (warnings do not stop it)."
)
@click.option(
    "--fps",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    help="Source frame rate for videos that have none in videos.csv or the interval table.",
)
@click.option(
    "--pattern",
    default="*_keypoints.json",
    show_default=True,
    help="File-name pattern of the OpenPose frame files; the frame number is the last number in it.",
)
@click.option(
    "--min-detected",
    type=click.FloatRange(0, 1),
    default=0.5,
    show_default=True,
    help="Reject an interval where fewer frames than this fraction show a person.",
)
@click.option(
    "--resample",
    default="soxr_hq",
    show_default=True,
    callback=_resample,
    help="Resampler to 16 kHz for log_mel_400: soxr_vhq/hq/mq/lq/qq, or a librosa res_type (fft, scipy, "
    "polyphase; kaiser_best, which PATS used, and kaiser_fast need resampy; linear, "
    "zero_order_hold and sinc_* need samplerate).",
)
@click.option(
    "--shard-hours",
    type=click.FloatRange(min=0, min_open=True),
    default=1.0,
    show_default=True,
    help="Hours of intervals per shard file.",
)
def ingest(
    raw: str,
    out: str,
    jobs: int | None,
    executor: str,
    strict: bool,
    fps: float | None,
    pattern: str,
    min_detected: float,
    resample: str,
    shard_hours: float,
) -> None:
    """Turn a raw corpus (OpenPose JSON, audio, word timings) into aligned HDF5 shards plus a manifest.

    RAW holds intervals.csv (the PATS interval table), optionally videos.csv (video_fn, fps), and the folders
    keypoints/, audio/ and transcripts/ (see DATASET.md). OUT receives shards/, manifest.csv, rejects.csv,
    vocab.txt and corpus.json. Re-running the same command resumes an interrupted run.

    \b
    Example:
      pats ingest raw/ corpus/ --jobs 2
      pats ingest /shared/raw/ corpus/ --executor dask://10.0.0.5:8786
    """
    from pats.executors import ExecutorError
    from pats.extract import Settings
    from pats.ingest import IngestError
    from pats.ingest import ingest as run
    from pats.raw import RawCorpusError

    summary = _run(
        "ingest",
        "intervals",
        run,
        (IngestError, RawCorpusError, ExecutorError),
        raw=raw,
        out=out,
        jobs=jobs,
        executor=executor,
        strict=strict,
        fps=fps,
        shard_seconds=shard_hours * 3600,
        settings=Settings(pattern=pattern, min_detected=min_detected, resample=resample),
    )
    click.echo("\n".join(summary.lines()))
    for r in summary.rejects[:10]:
        click.echo(f"  rejected: {r.message()}")
    if len(summary.rejects) > 10:
        click.echo(f"  ... and {len(summary.rejects) - 10} more in {out}/rejects.csv")
    if summary.ok + summary.partial == 0 and summary.rejects:
        raise click.ClickException(f"no interval of {raw} was ingested: every one was rejected ({out}/rejects.csv)")


@main.command()
@click.argument("out", type=click.Path(file_okay=False))
@click.option("--speakers", type=click.IntRange(min=1), default=4, show_default=True, help="Number of speakers.")
@click.option(
    "--minutes",
    type=click.FloatRange(min=0, min_open=True),
    default=10.0,
    show_default=True,
    help="Total minutes of intervals, over all speakers.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Random seed: the same seed gives the same bytes.")
@click.option("--styles", default=None, help="Comma-separated style presets, one per speaker (see docs/synth.md).")
@click.option("--faults", is_flag=True, help="Add deliberately broken inputs, listed in OUT/faults.csv.")
@click.option("--no-noise", is_flag=True, help="Write the clean pose: no jitter, drops, missed hands or extra people.")
@click.option(
    "--speech",
    type=click.Choice(SPEECH_SOURCES),
    default="synthetic",
    show_default=True,
    help="Speech-like synthetic sound, or real speech from espeak-ng where it is installed.",
)
@click.option(
    "--coupling",
    type=click.FloatRange(0.0, 1.0),
    default=None,
    help="Share of the gesture motion the audio determines, 0 to 1 (default: the calibrated value, "
    "see docs/synth.md); the rest moves alike but independently of the audio.",
)
@click.option("--force", is_flag=True, help="Overwrite OUT if it already holds a corpus.")
def synth(
    out: str,
    speakers: int,
    minutes: float,
    seed: int,
    styles: str | None,
    faults: bool,
    no_noise: bool,
    speech: str,
    coupling: float | None,
    force: bool,
) -> None:
    """Write a generated raw corpus with known speakers, styles and speech-driven gestures.

    OUT receives exactly the raw layout `pats ingest` reads (intervals.csv, videos.csv, keypoints/, audio/,
    transcripts/) plus truth/ (style parameters, loudness envelopes, stroke times, clean pose).

    \b
    Example:
      pats synth raw/ --speakers 4 --minutes 10 --seed 0 --faults
      pats synth null/ --speakers 2 --minutes 20 --coupling 0    # audio carries no information
    """
    from pathlib import Path

    from pats.synth import STYLE_PRESETS, Noise, synthesize

    target = Path(out)
    if target.exists() and any(target.iterdir()) and not force:
        raise click.ClickException(f"{out} is not empty; pass --force to overwrite it")
    names = _names(styles)
    unknown = [n for n in names or [] if n not in STYLE_PRESETS]
    if unknown:
        raise click.BadParameter(
            f"unknown style(s) {', '.join(unknown)}; presets: {', '.join(STYLE_PRESETS)}", param_hint="--styles"
        )
    if names and _given("speakers") and speakers != len(names):
        raise click.BadParameter(
            f"{len(names)} style(s) for {speakers} speakers; give one style per speaker, or leave out --speakers",
            param_hint="--styles",
        )
    report = _run(
        "synth",
        "videos",
        synthesize,
        (ValueError, RuntimeError),
        out=target,
        speakers=speakers,
        minutes=minutes,
        seed=seed,
        faults=faults,
        styles=names,
        noise=Noise.none() if no_noise else None,
        speech=speech,
        **({} if coupling is None else {"coupling": coupling}),
    )
    click.echo(
        f"wrote {out}: {len(report.speakers)} speakers ({', '.join(report.speakers)}), {report.n_videos} videos, "
        f"{report.n_intervals} intervals, {report.n_frames} OpenPose frames, "
        f"{report.audio_seconds / 60:.1f} min of {report.speech} audio, {report.n_faults} faults "
        f"in {report.elapsed_s:.1f} s"
    )


@main.command(name="import")
@click.argument("pats_dir", type=click.Path(exists=True, file_okay=False))
@click.argument("out", type=click.Path(file_okay=False))
@click.option("--speakers", default="all", show_default=True, help="Comma-separated speakers to import, or all.")
@click.option(
    "--float32",
    "float32",
    is_flag=True,
    help="Round the float arrays to float32 (half the size; the release is float64). "
    "Default: keep the released dtypes, losslessly.",
)
def import_(pats_dir: str, out: str, speakers: str, float32: bool) -> None:
    """Turn a released PATS folder (processed/<speaker>/<id>.h5 + cmu_intervals_df.csv) into a corpus of shards.

    Keeps pose/*, audio/*, text/tokens, text/bert, text/w2v and the text/meta words (read without
    running pickled code), in their released dtypes (so `pats export` gives the released arrays back bit
    for bit), honours missing_intervals.h5 and the transforms table, and lists what it could not use in
    OUT/rejects.csv.

    \b
    Examples:
      pats import pats/data corpus/ --speakers oliver,noah
      pats import pats/data corpus32/ --float32
    """
    from pats.release import RELEASE_TABLE, ReleaseError, import_release
    from pats.shards import CORPUS_JSON, SHARDS_DIR

    if not (Path(pats_dir) / RELEASE_TABLE).is_file():
        what = "a pats corpus, not" if (Path(pats_dir) / CORPUS_JSON).is_file() else "not"
        raise click.BadParameter(
            f"{pats_dir}: {what} a PATS release (no {RELEASE_TABLE}); give the released "
            "folder holding it and processed/",
            param_hint="PATS_DIR",
        )
    _check_out(pats_dir, out, (CORPUS_JSON, SHARDS_DIR), "a pats corpus")
    names = "all" if speakers == "all" else _names(speakers)
    summary = _run(
        "import",
        "intervals",
        import_release,
        (ReleaseError, OSError, ValueError),
        pats_dir=pats_dir,
        out=out,
        speakers=names,
        float32=float32,
    )
    click.echo("\n".join(summary.lines()))


@main.command()
@click.argument("corpus", type=click.Path(exists=True, file_okay=False))
@click.argument("out", type=click.Path(file_okay=False))
@click.option(
    "--layout",
    type=click.Choice(EXPORT_LAYOUTS),
    default="pats",
    show_default=True,
    help="The layout to write: pats, the released layout the original loader reads; parquet, one file "
    "per split for pandas and Hugging Face datasets (needs pyarrow: pip install 'pats[parquet]').",
)
@click.option("--speakers", default="all", show_default=True, help="Comma-separated speakers to export, or all.")
@click.option(
    "--keys",
    default=None,
    help="With --layout parquet: comma-separated keys to write, e.g. pose/normalize,audio/log_mel_400 "
    "[every key the corpus holds].",
)
def export(corpus: str, out: str, layout: str, speakers: str, keys: str | None) -> None:
    """Write a corpus in the released PATS layout, so code written for the original loader reads it, or as
    Parquet files for pandas and the Hugging Face ecosystem.

    --layout pats: OUT receives cmu_intervals_df.csv, cmu_intervals_df_transforms.csv, missing_intervals.h5
    and processed/<speaker>/<interval_id>.h5 with the released keys and dtypes (float64, text/meta); a
    corpus imported from the release gives back the released arrays bit for bit.

    --layout parquet: OUT receives train.parquet, dev.parquet and test.parquet (a split without intervals
    gets none), one row per interval: its manifest columns and one list column per key, in the stored
    dtypes (DATASET.md, section 6).

    \b
    Examples:
      pats export corpus/ pats_layout/ --layout pats
      pats export corpus/ corpus_parquet/ --layout parquet --keys pose/normalize,audio/log_mel_400
    """
    from pats.release import PROCESSED, RELEASE_TABLE, ReleaseError, write_release
    from pats.shards import CORPUS_JSON

    if not (Path(corpus) / CORPUS_JSON).is_file() and not (Path(corpus) / RELEASE_TABLE).is_file():
        raise click.BadParameter(
            f"{corpus}: not a pats corpus (no {CORPUS_JSON}); give a folder written by `pats ingest` or `pats import`",
            param_hint="CORPUS",
        )
    names = "all" if speakers == "all" else _names(speakers)
    if layout == "parquet":
        from pats.parquet import PARQUET_FILES, ParquetError, write_parquet
        from pats.shards import KEYS

        wanted = None if keys is None else _names(keys) or []
        unknown = [k for k in wanted or [] if k not in KEYS]
        if unknown or wanted == []:
            raise click.BadParameter(
                f"{', '.join(unknown) or 'none given'}: give keys out of {', '.join(KEYS)}", param_hint="--keys"
            )
        _check_out(corpus, out, tuple(PARQUET_FILES.values()), "a parquet export")
        parquet_summary = _run(
            "export",
            "intervals",
            write_parquet,
            (ParquetError, ReleaseError, OSError, ValueError),
            source=corpus,
            out=out,
            speakers=names,
            keys=wanted,
        )
        click.echo("\n".join(parquet_summary.lines()))
        return
    if keys is not None:
        raise click.UsageError("--keys goes with --layout parquet; --layout pats writes every released key")
    _check_out(corpus, out, (RELEASE_TABLE, PROCESSED), "an exported release")
    summary = _run(
        "export",
        "intervals",
        write_release,
        (ReleaseError, OSError, ValueError),
        source=corpus,
        out=out,
        speakers=names,
    )
    click.echo("\n".join(summary.lines()))


class _TrainBar:
    """Progress of a bench run from its events: one :class:`_Bar` per stage (a trained run, a classifier, the
    permutation test); dev scores, with their metric's name and true sign, and skips as lines."""

    stage: str | None
    grid_runs: int | None
    grid_at: float | None

    def __init__(self) -> None:
        self.stage, self.bar = None, _Bar("")
        self.grid_runs, self.grid_at = None, None

    def _to(self, stage: str, unit: str) -> _Bar:
        if stage != self.stage:
            self.bar.close()
            self.stage, self.bar = stage, _Bar(stage, unit)
        return self.bar

    def __call__(self, event: dict) -> None:
        kind = event["event"]
        if kind == "step":
            self._to(f"train {event['run']}", "steps")(event["step"], event["steps"])
        elif kind == "progress":
            self._to(event["stage"], event.get("unit", ""))(event["done"], event["total"])
        elif kind == "eval" and event["dev"] is not None:
            metric = event.get("metric", event.get("select", ""))
            click.echo(f"  {event['run']}: step {event['step']}, dev {metric} {event['dev']:.4f}", err=True)
        elif kind == "skipped":
            click.echo(f"warning: {event['message']}", err=True)
        elif kind == "reused":
            click.echo(event["message"], err=True)
        elif kind == "grid":
            self._grid(event)

    def _grid(self, event: dict) -> None:
        """The whole suite's progress: a line when a run starts or ends, and in a log every interval."""
        now, every = time.monotonic(), _progress_seconds()
        if every <= 0 and not self.bar.tty:
            return
        turned = event["runs_done"] != self.grid_runs or self.grid_at is None
        if not turned and (self.bar.tty or now - cast(float, self.grid_at) < every):  # not turned: grid_at is set
            return
        self.grid_runs, self.grid_at = event["runs_done"], now
        if self.bar.tty:  # the line goes below the finished run's bar, not through it
            self.bar.close()
            self.stage, self.bar = None, _Bar("")
        share = f"{100 * event['done'] / event['total']:.0f}%" if event["total"] else "?"
        eta = "ETA ?" if event["eta_s"] is None else f"ETA {_duration(event['eta_s'])}"
        if event["done"] >= event["total"]:
            eta = "done"
        click.echo(
            f"grid {event['suite']}: {event['runs_done']}/{event['runs']} runs, {event['done']}/"
            f"{event['total']} training steps ({share}), {eta}",
            err=True,
        )

    def close(self) -> None:
        self.bar.close()


@main.command()
@click.option(
    "--model",
    "model_name",
    type=click.Choice(GENERATORS),
    default="mixstage",
    show_default=True,
    help="The model to train and score.",
)
@click.option(
    "--suite",
    type=click.Choice(list(SUITES)),
    default=None,
    help="Run a paper grid instead: table1 (2, 4, 8 speakers; all five models) or table2 (those sets "
    "and the four attribute pairs; MUNIT, StAGE, Mix-StAGE).",
)
@click.option("--models", default=None, help="With --suite: comma-separated models [the table's own].")
@click.option("--corpus", type=click.Path(exists=True, file_okay=False), required=True, help="An ingested corpus.")
@click.option(
    "--speakers", default=None, help="Comma-separated speaker set, e.g. corden,lec_cosmic (not with --suite)."
)
@click.option(
    "--preset",
    type=click.Choice(sorted(PRESET_SCALES)),
    default="cpu",
    show_default=True,
    help="cpu: every width scaled down together; paper: the published widths.",
)
@click.option("--seeds", default="0", show_default=True, help="Comma-separated training seeds.")
@click.option("--steps", type=click.IntRange(min=1), default=1000, show_default=True, help="Training iterations.")
@click.option(
    "--device",
    default="cpu",
    show_default=True,
    help="Where to train: cpu, cuda (the current GPU), cuda:N, or mps where torch has it.",
)
@click.option("--batch-size", type=click.IntRange(min=1), default=16, show_default=True)
@click.option("--eval-every", type=click.IntRange(min=1), default=None, help="Dev evaluation interval [steps/10].")
@click.option(
    "--select",
    type=click.Choice(SELECT_KEYS),
    default=None,
    help="Model selection on dev: lowest L1, highest PCK or lowest spatialNorm [l1; spatialNorm, the "
    "only one, under --protocol official].",
)
@click.option(
    "--protocol",
    type=click.Choice(PROTOCOLS),
    default="paper",
    show_default=True,
    help="paper: 64-frame test windows, resampled audio, clean metrics, transfer to every other "
    "speaker. official: the official code's evaluation: strided audio, whole test intervals "
    "generated and scored as one call each (compat metrics), transfer to the next speaker, "
    "selection on dev spatialNorm (docs/bench.md, Protocols).",
)
@click.option(
    "--lr",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    help="Learning rate of every optimiser [the model's own: 1e-4, the paper's, for 60k steps].",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    default="bench",
    show_default=True,
    help="Run folder: checkpoints, results.json, results.csv, table.md. Re-running resumes.",
)
@click.option(
    "--truth",
    type=click.Path(exists=True, dir_okay=False),
    default=None,
    help="The ground truth of a synthetic corpus (RAW/truth/truth.h5 of `pats synth`): adds the oracle "
    "control and the stroke-timing F1.",
)
@click.option(
    "--permutations",
    type=click.IntRange(min=1),
    default=199,
    show_default=True,
    help="Re-pairings of audio and test intervals in the permutation test of audio use (smallest p: 1 / (N + 1)).",
)
@click.option(
    "--rescore",
    is_flag=True,
    help="Score a finished run again [a run whose results.json has these settings on this corpus is kept].",
)
def bench(
    model_name: str,
    suite: str | None,
    models: str | None,
    corpus: str,
    speakers: str | None,
    preset: str,
    seeds: str,
    steps: int,
    device: str,
    batch_size: int,
    eval_every: int | None,
    select: str | None,
    protocol: str,
    lr: float | None,
    out: str,
    truth: str | None,
    permutations: int,
    rescore: bool,
) -> None:
    """Train, select on dev, and score a model with PCK, mode F1 (weighted and per-speaker macro),
    diversity, FID, beat consistency and (for multi-speaker models) style transfer, beside controls scored
    the same way: the mean pose, a random training window, the model driven by another interval's audio,
    and with --truth the audio-determined oracle of a synthetic corpus. --protocol official evaluates as the
    official Mix-StAGE code does (a run folder keeps the protocol it was made with).

    \b
    Examples:
      pats bench --model mixstage --corpus corpus/ --speakers corden,lec_cosmic --steps 500 --out runs/ms
      pats bench --suite table1 --corpus corpus/ --steps 3000 --lr 1e-3 --select pck --out runs/tables
      pats bench --corpus syn/corpus --speakers corden,lec_cosmic --truth syn/raw/truth/truth.h5 --out runs/syn
      pats bench --corpus corpus/ --speakers corden,lec_cosmic,oliver --protocol official --out runs/official
    """
    from pats import distributed
    from pats.bench import check_device, run_bench, run_suite

    if suite is None and not speakers:
        raise click.UsageError("give --speakers (or --suite)")
    if suite is not None and speakers:
        raise click.UsageError("--speakers and --suite exclude each other: a suite has its own speaker sets")
    if suite is None and models is not None:
        raise click.UsageError("--models goes with --suite; for one model give --model")
    if suite is not None and _given("model_name"):
        raise click.UsageError("--model is for one run; with --suite give --models (comma-separated)")
    try:
        seed_list = tuple(int(x) for x in _items(seeds))
    except ValueError:
        raise click.BadParameter(f"not a comma-separated list of integers: {seeds!r}", param_hint="--seeds") from None
    if min(seed_list) < 0 or len(set(seed_list)) != len(seed_list):
        raise click.BadParameter(f"give distinct integers >= 0, not {seeds!r}", param_hint="--seeds")
    if suite is not None and models is not None:
        unknown = [m for m in _names(models) or [] if m not in GENERATORS]
        if unknown or not _names(models):
            raise click.BadParameter(
                f"{', '.join(unknown) or 'none given'}: give models out of {', '.join(GENERATORS)}",
                param_hint="--models",
            )
    try:
        check_device(device)
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--device") from None
    common: dict[str, Any] = dict(
        preset=preset,
        seeds=seed_list,
        steps=steps,
        device=device,
        out=out,
        batch_size=batch_size,
        eval_every=eval_every,
        select=select,
        model_settings={} if lr is None else {"lr": lr},
        truth=truth,
        permutations=permutations,
        protocol=protocol,
        rescore=rescore,
    )
    report = None
    try:
        common["device"] = distributed.init_from_env(device)  # under torchrun: data-parallel, one device a rank
        main_rank = distributed.is_main()  # only rank 0 reports, evaluates and writes
        report = _TrainBar() if main_rank else None
        if suite is None:
            run_bench(corpus, model=model_name, speakers=_names(speakers), progress=report, **common)
            table = Path(out) / "table.md"
        else:
            run_suite(corpus, suite, models=_names(models), progress=report, **common)
            table = Path(out) / f"{suite}.md"
    except (ValueError, RuntimeError, OSError) as exc:
        raise click.ClickException(str(exc)) from None
    finally:
        distributed.cleanup()
        if report is not None:
            report.close()
    if not main_rank:
        return
    click.echo(table.read_text(encoding="utf-8"))
    click.echo(f"results: {table}" + ("" if suite else f", {out}/results.json, {out}/results.csv"))


@main.command()
@click.argument("run", type=click.Path(exists=True, file_okay=False))
@click.option("--out", type=click.Path(file_okay=False), default=None, help="Where to write [RUN/render].")
@click.option(
    "--corpus",
    type=click.Path(exists=True, file_okay=False),
    default=None,
    help="The corpus, if it moved since the run.",
)
@click.option("--windows", type=click.IntRange(min=1), default=4, show_default=True, help="Test windows to animate.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed for choosing the windows.")
@click.option(
    "--audio",
    type=click.Path(exists=True, file_okay=False),
    default=None,
    help="The raw corpus folder that was ingested: the videos carry their windows' sound [silent videos].",
)
def render(run: str, out: str | None, corpus: str | None, windows: int, seed: int, audio: str | None) -> None:
    """Pictures of a `pats bench` run: skeleton videos of ground truth beside the generated gestures (H.264,
    with each window's sound where --audio names the raw corpus), the style x content grid of style transfer
    (the fraction classified as the target), a t-SNE of the gesture space, dev curves, and report.html, all
    of them with the run's tables on one page for a browser.

    \b
    Example:
      pats render runs/ms --windows 4 --audio raw/
    """
    from pats.bench import read_results, render_run

    try:
        read_results(run)
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="RUN") from None
    bar = _Bar("render", "videos")
    try:
        written = render_run(run, out, corpus=corpus, windows=windows, seed=seed, audio=audio, progress=bar)
    except (OSError, ValueError, KeyError) as exc:
        raise click.ClickException(f"{run}: cannot render ({exc})") from None
    finally:
        bar.close()
    for path in written:
        click.echo(str(path))


def _split_table(corpus: Corpus) -> str:
    table = corpus.summary()
    if not len(table):
        return "no intervals"
    wide = table.pivot_table(
        index="speaker", columns="split", values=["intervals", "hours"], aggfunc="sum", fill_value=0
    )
    return wide.to_string(float_format=lambda x: f"{x:.3f}")


@main.command()
@click.argument("corpus", type=click.Path(exists=True, file_okay=False))
@click.option(
    "--by",
    type=click.Choice(SPLIT_METHODS),
    default="predefined",
    show_default=True,
    help="predefined: the interval table's dataset column; ratio: seeded, per speaker, whole videos; "
    "file: a CSV with columns interval_id, split.",
)
@click.option(
    "--ratios", default="0.7,0.1", show_default=True, help="Train and dev shares for --by ratio; test gets the rest."
)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed for --by ratio.")
@click.option("--file", "list_file", type=click.Path(exists=True, dir_okay=False), help="The list for --by file.")
@click.option("--speakers", default=None, help="Comma-separated speakers that must have data in every split.")
def split(corpus: str, by: str, ratios: str, seed: int, list_file: str | None, speakers: str | None) -> None:
    """Assign train/dev/test to every interval of a corpus and write it into its manifest.

    No video is ever split across two splits by --by ratio; the same corpus and seed give the same split on
    any machine. Prints intervals and hours per speaker and split.

    \b
    Example:
      pats split corpus/ --by ratio --ratios 0.7,0.1 --seed 0
    """
    from pats.corpus import CorpusError
    from pats.splits import SplitError, missing_splits
    from pats.splits import split as run

    for option, needs in (("ratios", "ratio"), ("seed", "ratio"), ("list_file", "file")):
        if _given(option) and by != needs:
            flag = "--file" if option == "list_file" else f"--{option}"
            raise click.UsageError(f"{flag} goes with --by {needs}, not --by {by}")
    try:
        shares = [float(x) for x in _items(ratios)]
    except ValueError:
        raise click.ClickException(f"--ratios {ratios!r}: give two numbers such as 0.7,0.1") from None
    names = _names(speakers)
    try:
        result = run(corpus, by=by, ratios=shares, seed=seed, file=list_file, speakers=names)
    except (SplitError, CorpusError) as exc:
        raise click.ClickException(str(exc)) from None
    click.echo(_split_table(result))
    gaps = missing_splits(result.manifest, sorted(set(result.manifest.speaker[result.manifest.status != "rejected"])))
    if gaps:
        click.echo("note: no data for " + "; ".join(gaps))
    click.echo(f"split written to {corpus}/manifest.csv (digest {result.info['split']['digest']})")


@main.command()
@click.argument("corpus", type=click.Path(exists=True, file_okay=False))
@click.option(
    "--card",
    is_flag=True,
    help="Print a Markdown dataset card instead (Hugging Face front matter, speakers, splits, rejections, "
    "provenance digests, format, licence, citation); redirect it to a file, e.g. README.md.",
)
def info(corpus: str, card: bool) -> None:
    """Summarise an ingested corpus: intervals, hours and frames per speaker and split, and the rejections.

    \b
    Examples:
      pats info corpus/
      pats info corpus/ --card > corpus/README.md
    """
    from pats.corpus import Corpus, CorpusError

    try:
        c = Corpus(corpus)
    except CorpusError as exc:
        raise click.ClickException(str(exc)) from None
    if card:
        from pats.card import dataset_card

        try:
            click.echo(dataset_card(c), nl=False)
        except (CorpusError, OSError, ValueError) as exc:
            raise click.ClickException(f"{corpus}: cannot make the card ({exc})") from None
        return
    table = c.summary()
    click.echo(table.to_string(index=False, float_format=lambda x: f"{x:.3f}") if len(table) else "no intervals")
    rejects = c.rejects
    m = c.manifest
    click.echo(
        f"{len(m)} rows: {int((m.status == 'ok').sum())} complete, {int((m.status == 'partial').sum())} "
        f"with a modality missing, {int((m.status == 'rejected').sum())} rejected; "
        f"{len(rejects)} rejection(s) in rejects.csv"
    )
    for code, n in rejects["code"].value_counts().sort_index().items():
        click.echo(f"  {code}: {n}")


@main.command()
@click.argument("corpus", type=click.Path(exists=True, file_okay=False))
def validate(corpus: str) -> None:
    """Check a corpus: every shard against the schema and its checksums, every manifest row against its
    arrays, and the folder for stray partial files and shards the manifest does not name (see DATASET.md).

    Prints one line per problem and exits with 1, or a single OK line.

    \b
    Example:
      pats validate corpus/
    """
    from pats.shards import CORPUS_JSON, MANIFEST, SHARDS_DIR
    from pats.validate import validate as run

    if not any((Path(corpus) / name).exists() for name in (CORPUS_JSON, MANIFEST, SHARDS_DIR)):
        raise click.BadParameter(
            f"{corpus}: not a pats corpus (no {CORPUS_JSON}, {MANIFEST} or {SHARDS_DIR}/); "
            "give a folder written by `pats ingest` or `pats import`",
            param_hint="CORPUS",
        )
    bar = _Bar("validate", "shards")
    try:
        report = run(corpus, progress=bar)
    finally:
        bar.close()
    for problem in report.problems:
        click.echo(str(Path(corpus) / str(problem)))
    if report.problems:
        raise SystemExit(1)
    click.echo(f"OK: {report.shards} shards, {report.intervals} intervals checked")


if __name__ == "__main__":
    main()
