"""Which TextGrid tier gives the words: word tiers by name, a recorded guess otherwise, utterance tiers refused.

The TextGrids are variants of the real MFA output in ../shared/data/speech/mfa (tiers `words`, `phones`),
rebuilt in tmp_path: the word tier renamed `word` and placed after a `phone` tier (as praatio writes
them), unnamed tiers, and an utterance tier (the words between two silences joined into one label).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import rawcorpus as rc
from helpers import assert_valid
from pats import Corpus, transcripts
from pats.ingest import ingest
from pats.rejects import ACTIONS, CODES
from pats.transcripts import TranscriptError, read_words
from wordfiles import write_long_textgrid, write_short_textgrid

Tier = tuple[str, str, list]


def _real(shared_data: Path, stem: str = "acoustic_corpus") -> tuple[float, dict[str, list]]:
    """The tiers of a real MFA TextGrid (short format, one value a line): xmax and {name: intervals}."""
    lines = [line.strip() for line in (shared_data / "speech" / "mfa" / f"{stem}.TextGrid").read_text().splitlines()]
    assert lines[:2] == ['File type = "ooTextFile"', 'Object class = "TextGrid"'] and lines[5] == "<exists>"
    xmax, i, tiers = float(lines[4]), 7, {}
    for _ in range(int(lines[6])):
        assert lines[i] == '"IntervalTier"'
        name, n = lines[i + 1].strip('"'), int(lines[i + 4])
        i += 5
        tiers[name] = [
            (float(lines[i + 3 * k]), float(lines[i + 3 * k + 1]), lines[i + 3 * k + 2][1:-1]) for k in range(n)
        ]
        i += 3 * n
    assert set(tiers) == {"words", "phones"}
    return xmax, tiers


def _utterances(words: list) -> list:
    """The word intervals joined into one interval per stretch of speech between silences."""
    out, run = [], []
    for a, b, text in words + [(words[-1][1], words[-1][1], "")]:
        if text.strip().lower() in transcripts.NON_WORDS:
            if run:
                out.append((run[0][0], run[-1][1], " ".join(t for _, _, t in run)))
                run = []
            if b > a:
                out.append((a, b, text))
        else:
            run.append((a, b, text))
    return out


def _notes(path: Path) -> list[tuple[str, str]]:
    return [(w.code, w.message) for w in transcripts.read_transcript(path).warnings]


@pytest.mark.parametrize("writer", [write_long_textgrid, write_short_textgrid])
def test_word_tier_named_word_after_a_phone_tier(shared_data: Path, tmp_path: Path, writer) -> None:
    xmax, tiers = _real(shared_data)
    original = read_words(shared_data / "speech" / "mfa" / "acoustic_corpus.TextGrid")
    assert len(original) == 58
    for i, (phone, word) in enumerate([("phone", "word"), ("Phones", "Word"), ("phones", " WORDS ")]):
        path = tmp_path / f"praatio{i}.TextGrid"
        writer(path, [("IntervalTier", phone, tiers["phones"]), ("IntervalTier", word, tiers["words"])], xmax)
        assert read_words(path) == original, word  # not the phones of the first tier
        assert _notes(path) == [], word  # a tier named for words is no guess


def test_first_interval_tier_is_used_and_the_guess_recorded(shared_data: Path, tmp_path: Path) -> None:
    xmax, tiers = _real(shared_data)
    path = tmp_path / "unnamed.TextGrid"
    write_long_textgrid(
        path,
        [
            ("TextTier", "beats", [(1.0, "b")]),
            ("IntervalTier", "Tier 1", tiers["words"]),
            ("IntervalTier", "Tier 2", tiers["phones"]),
        ],
        xmax,
    )
    assert read_words(path) == read_words(shared_data / "speech" / "mfa" / "acoustic_corpus.TextGrid")
    [(code, message)] = _notes(path)
    assert code == "words_tier_guessed" and code in CODES
    assert "'Tier 1'" in message and "'Tier 2'" in message and "words" in message


@pytest.mark.parametrize("writer", [write_long_textgrid, write_short_textgrid])
@pytest.mark.parametrize("name", ["words", "utterances"])
def test_an_utterance_tier_is_refused(shared_data: Path, tmp_path: Path, writer, name: str) -> None:
    xmax, tiers = _real(shared_data)
    utts = _utterances(tiers["words"])
    assert max(len(t.split()) for _, _, t in utts) >= 10  # the real speech makes long utterances
    path = tmp_path / "utt.TextGrid"
    writer(path, [("IntervalTier", name, utts), ("IntervalTier", "phones", tiers["phones"])], xmax)
    with pytest.raises(TranscriptError) as info:
        read_words(path)
    assert info.value.code == "no_word_timings" and info.value.code in CODES
    assert str(info.value).startswith(f"{path}: ") and f"tier {name!r}" in str(info.value)
    assert "no word timings" in str(info.value)


def test_the_whole_lab_transcript_as_one_interval_is_refused(shared_data: Path, tmp_path: Path) -> None:
    xmax, _ = _real(shared_data)
    lab = (shared_data / "speech" / "mfa" / "acoustic_corpus.lab").read_text().strip()
    path = tmp_path / "one.TextGrid"
    write_short_textgrid(path, [("IntervalTier", "transcript", [(0.0, xmax, lab)])], xmax)
    with pytest.raises(TranscriptError, match="no word timings") as info:
        read_words(path)
    assert info.value.code == "no_word_timings"


def test_utterance_rule_needs_most_labels_to_hold_several_words(tmp_path: Path) -> None:
    """Multi-word labels in at most half of the labelled intervals are words ("New York"); in more, utterances."""

    def grid(labels: list[str]) -> Path:
        items = [(float(i), i + 1.0, w) for i, w in enumerate(labels)]
        path = tmp_path / f"g{len(labels)}_{sum(' ' in w for w in labels)}.TextGrid"
        write_long_textgrid(path, [("IntervalTier", "words", items)], float(len(labels)))
        return path

    assert read_words(grid(["New York", "is", "big", "San Francisco", "", "sil"])).word.tolist() == [
        "New York",
        "is",
        "big",
        "San Francisco",
    ]  # 2 of 4: silence and empty intervals do not count
    with pytest.raises(TranscriptError, match="no word timings"):
        read_words(grid(["New York", "is", "big city", "San Francisco", "sp"]))  # 3 of 4
    with pytest.raises(TranscriptError, match="no word timings"):
        read_words(grid(["two\twords"]))  # any whitespace separates words
    assert len(read_words(grid(["", "sil"]))) == 0  # no labels at all: an empty word table, no error


def test_csv_and_gentle_report_no_warnings(tmp_path: Path) -> None:
    (tmp_path / "w.csv").write_text("Word,Start,End\nNew York,0.0,0.5\n")
    got = transcripts.read_transcript(tmp_path / "w.csv")
    assert got.words.word.tolist() == ["New York"] and got.warnings == ()


def test_codes_and_warning_action_are_defined() -> None:
    assert "warning" in ACTIONS
    for code in ("words_tier_guessed", "no_word_timings"):
        assert code in CODES


# ---------------------------------------------------------------- end to end through ingest


@pytest.fixture(scope="module")
def tier_corpus(shared_data: Path, tmp_path_factory) -> tuple[Path, Path]:
    xmax, tiers = _real(shared_data)
    raw = tmp_path_factory.mktemp("raw_tiers")
    (raw / "transcripts").mkdir()
    grids = {
        "named": [("IntervalTier", "phone", tiers["phones"]), ("IntervalTier", "word", tiers["words"])],
        "guessed": [("IntervalTier", "Tier 1", tiers["words"]), ("IntervalTier", "Tier 2", tiers["phones"])],
        "utter": [
            ("IntervalTier", "utterance", _utterances(tiers["words"])),
            ("IntervalTier", "phones", tiers["phones"]),
        ],
    }
    for name, tg in grids.items():
        rc.video(raw, name, 4.0, words=False)
        write_long_textgrid(raw / "transcripts" / f"{name}.TextGrid", tg, xmax)
    rc.table(raw, [(f"{name}1", "alice", "train", "0.0", "3.5", name) for name in grids], {name: 30 for name in grids})
    out = tmp_path_factory.mktemp("out_tiers")
    ingest(raw, out, jobs=1)
    assert_valid(out)
    return raw, out


def test_ingest_reads_words_from_the_word_tier(shared_data: Path, tier_corpus) -> None:
    _, out = tier_corpus
    c = Corpus(out)
    expect = read_words(shared_data / "speech" / "mfa" / "acoustic_corpus.TextGrid").select_by_end(0.0, 3.5)
    assert len(expect) > 3
    for iid in ("named1", "guessed1"):
        assert c.words(iid)["word"].tolist() == expect.word.tolist(), iid
        assert c.row(iid).status == "ok"


def test_ingest_records_the_guessed_tier_and_refuses_the_utterance_tier(tier_corpus) -> None:
    _, out = tier_corpus
    c = Corpus(out)
    got = {(r.interval_id, r.modality, r.file, r.code, r.action) for r in c.rejects.itertuples()}
    assert got == {
        ("guessed1", "text", "transcripts/guessed.TextGrid", "words_tier_guessed", "warning"),
        ("utter1", "text", "transcripts/utter.TextGrid", "no_word_timings", "modality missing"),
    }
    reason = c.rejects.set_index("interval_id").loc["utter1", "reason"]
    assert "'utterance'" in reason and "no word timings" in reason
    assert "'Tier 1'" in c.rejects.set_index("interval_id").loc["guessed1", "reason"]
    row = c.row("utter1")
    assert row.status == "partial" and row.missing == "text"
    assert c.read("utter1", "pose/data").shape[0] == row.n_frames
    assert not any(" " in w for w in c.vocab.words), "an utterance entered the vocabulary as one form"
    assert "acoustic" in c.vocab.words and np.all(c.read("named1", "text/tokens") != 1)


def test_strict_ingest_stops_at_a_rejection_not_at_a_warning(tier_corpus, tmp_path: Path) -> None:
    from pats.ingest import IngestError

    raw, _ = tier_corpus
    table = (raw / "intervals.csv").read_text().splitlines()
    only_guessed = tmp_path / "raw"
    import shutil

    shutil.copytree(raw, only_guessed)
    (only_guessed / "intervals.csv").write_text("\n".join([table[0]] + [r for r in table[1:] if "guessed" in r]) + "\n")
    ingest(only_guessed, tmp_path / "ok", jobs=1, strict=True)  # the warning is recorded, nothing stops
    assert Corpus(tmp_path / "ok").rejects["action"].tolist() == ["warning"]
    with pytest.raises(IngestError, match="no word timings"):
        ingest(raw, tmp_path / "stops", jobs=1, strict=True)
