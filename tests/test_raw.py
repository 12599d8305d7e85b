import pytest

import rawcorpus as rc
from pats.raw import RawCorpus, RawCorpusError, parse_time, unsafe, video_key


@pytest.mark.parametrize(
    "text,seconds",
    [
        ("30.866", 30.866),
        ("2019-09-26 00:00:30.866666555", 30.866666555),
        ("00:01:37.130464", 97.130464),
        ("1:02:03", 3723.0),
        ("0 days 00:00:05.5", 5.5),
        (12, 12.0),
    ],
)
def test_parse_time_reads_seconds_clock_and_pats_timestamps(text, seconds):
    assert parse_time(text) == pytest.approx(seconds, abs=1e-9)


@pytest.mark.parametrize("text", ["", "soon", "-3", "nan", "2019-09-26 later"])
def test_parse_time_refuses_nonsense(text):
    with pytest.raises(ValueError):
        parse_time(text)


def test_video_key_is_the_pats_convention():
    assert video_key("Brexit II - Last Week.mp4") == "Brexit_II_-_Last_Week"
    assert video_key("clip.part1.mp4") == "clip"


@pytest.mark.parametrize("name", ["", "..", "../x", "a/b", "a\\b", "a\x00b", "tab\there"])
def test_unsafe_names(name):
    assert unsafe(name)


@pytest.mark.parametrize("name", ["cmu0000033570", "lec_cosmic|mirror", "202946", "a b"])
def test_safe_names(name):
    assert unsafe(name) is None


def test_plan_resolves_files_and_frame_rates(tmp_path):
    rc.video(tmp_path, "v1", 2.0)
    rc.video(tmp_path, "v2", 2.0)
    (tmp_path / "audio" / "v1.mp3").write_bytes(b"")  # wav wins over mp3 for the same stem
    (tmp_path / "audio" / "i2.flac").write_bytes(b"")  # a per-interval file wins over the video's
    (tmp_path / "transcripts" / "i2.TextGrid").write_text("")
    rc.table(
        tmp_path, [("i1", "s", "train", "0.5", "1.5", "v1"), ("i2", "s", "dev", "0.5", "1.5", "v2")], {"v1": 29.97}
    )
    tasks, rejects = RawCorpus(tmp_path, fps=24).plan()
    assert not rejects
    t1, t2 = tasks
    assert t1.fps == 29.97 and t2.fps == 24  # videos.csv, then the --fps default
    assert (t1.audio.path, t1.audio.offset, t1.audio.per_interval) == ("audio/v1.wav", 0.5, False)
    assert (t2.audio.path, t2.audio.offset, t2.audio.per_interval) == ("audio/i2.flac", 0.0, True)
    assert t2.transcript.path == "transcripts/i2.TextGrid" and t1.transcript.path == "transcripts/v1.csv"
    assert t1.duration == pytest.approx(1.0)


def test_a_folder_without_an_interval_table_is_refused(tmp_path):
    with pytest.raises(RawCorpusError, match="no interval table"):
        RawCorpus(tmp_path)
    (tmp_path / "intervals.csv").write_text("interval_id,speaker\n1,a\n")
    with pytest.raises(RawCorpusError, match="missing column"):
        RawCorpus(tmp_path)
