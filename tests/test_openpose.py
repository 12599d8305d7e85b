import json
import os
import threading
import time

import numpy as np
import pytest

from pats import openpose as op
from pats import skeleton as sk


def _body(n, seed=0, offset=0.0):
    rng = np.random.default_rng(seed)
    b = np.zeros((n, 3))
    b[:, :2] = rng.uniform(10, 600, (n, 2)) + offset
    b[:, 2] = rng.uniform(0.2, 1.0, n)
    return b


def _frame(people, version=1.3, suffix="_2d", person_id=True):
    out = []
    for body, left, right in people:
        p = {
            f"pose_keypoints{suffix}": body.ravel().tolist(),
            f"face_keypoints{suffix}": [],
            f"hand_left_keypoints{suffix}": [] if left is None else left.ravel().tolist(),
            f"hand_right_keypoints{suffix}": [] if right is None else right.ravel().tolist(),
        }
        if person_id:
            p = {"person_id": [-1], **p}
        out.append(p)
    return json.dumps({"version": version, "people": out}).encode()


@pytest.mark.parametrize(
    "version,suffix,person_id", [(1.0, "", False), (1.2, "_2d", False), (1.3, "_2d", True), (1.7, "_2d", True)]
)
def test_body25_and_hands_map_to_pats_order(version, suffix, person_id):
    body, left, right = _body(25), _body(21, 1), _body(21, 2)
    kp = op.parse_frame(_frame([(body, left, right)], version, suffix, person_id))
    assert kp.shape == (1, 52, 3) and kp.dtype == np.float32
    for pats_j, op_j in enumerate(sk.OPENPOSE_BODY["BODY_25"]):
        assert np.allclose(kp[0, pats_j], body[op_j])
    assert np.allclose(kp[0, 10:31], left) and np.allclose(kp[0, 31:52], right)


def test_coco18_is_told_apart_by_length_and_missing_hands_are_zero():
    body = _body(18)
    kp = op.parse_frame(_frame([(body, None, None)]))
    assert np.allclose(kp[0, sk.REYE], body[14]) and np.allclose(kp[0, sk.LEYE], body[15])
    assert (kp[0, 10:] == 0).all()


def test_several_people_and_nobody():
    kp = op.parse_frame(_frame([(_body(25), None, None), (_body(25, 5), None, None)]))
    assert kp.shape == (2, 52, 3)
    assert op.parse_frame(b'{"version":1.3,"people":[]}').shape == (0, 52, 3)


def test_values_are_the_float32_of_the_json_numbers_exactly_and_beyond_float32_is_refused():
    body, left, right = _body(25, 3), _body(21, 4), None
    kp = op.parse_frame(_frame([(body, left, right), (_body(18, 5), None, _body(21, 6))]))
    assert kp[0, :10].tobytes() == body[list(sk.OPENPOSE_BODY["BODY_25"])].astype(np.float32).tobytes()
    assert kp[0, 10:31].tobytes() == left.astype(np.float32).tobytes() and not kp[0, 31:].any()
    assert kp[1, 31:].tobytes() == _body(21, 6).astype(np.float32).tobytes() and not kp[1, 10:31].any()
    midpoint = 2.0**128 - 2.0**103  # halfway between FLT_MAX and 2^128: rounds to infinity
    for value, finite in ((3.4028235e38, True), (np.nextafter(midpoint, 0), True), (midpoint, False), (1e300, False)):
        b = _body(25)
        b[3, 0] = value
        data = _frame([(b, None, None)])
        if finite:
            assert op.parse_frame(data)[0, sk.OPENPOSE_BODY["BODY_25"].index(3), 0] == np.float32(3.4028235e38)
        else:
            with pytest.raises(op.OpenPoseError, match="beyond float32"):
                op.parse_frame(data, "f.json")


def test_read_bytes_reads_a_whole_file_of_any_size(tmp_path):
    for size in (0, 1, 4096, 3 << 20):
        path = tmp_path / f"f{size}"
        data = np.random.default_rng(size).integers(0, 256, size, dtype=np.uint8).tobytes()
        path.write_bytes(data)
        assert op.read_bytes(path) == data
    with pytest.raises(op.OpenPoseError, match="cannot be read"):
        op.read_frame(tmp_path / "missing_keypoints.json")


def test_an_element_of_an_earlier_document_still_alive_costs_no_frame():
    # simdjson refuses to reuse a parser while any element of its last document lives (held by a traceback or
    # a cycle the collector has not reached yet); a CI run once lost a good frame to that.
    held = op._PARSER.parse(b'{"people": [{"pose_keypoints_2d": []}]}')["people"]
    body = _body(25)
    kp = op.parse_frame(_frame([(body, None, None)]))
    assert np.allclose(kp[0, sk.NECK], body[sk.OPENPOSE_BODY["BODY_25"][sk.NECK]])
    assert len(held) == 1  # still alive, and still readable
    assert op.parse_frame(_frame([(body, None, None)])).shape == (1, 52, 3)  # the fresh parser is reused


@pytest.mark.parametrize(
    "data,why",
    [
        (b'{"version":1.3,"people":[{"pose_keypoints_2d":[1,2,', "not valid JSON"),
        (b"\xff\xfe\x00garbage", "not valid JSON"),
        (b"[1,2,3]", "no 'people'"),
        (b'{"people": 3}', "not a list"),
        (b'{"people":[{"pose_keypoints_2d":[1,2,3,4]}]}', "expected 75"),
        (b'{"people":[{"pose_keypoints_2d":["a",2,3]}]}', "not a flat list of numbers"),
        (b'{"people":[{"face_keypoints_2d":[]}]}', "no 'pose_keypoints_2d'"),
        (
            b'{"people":[{"pose_keypoints_2d":'
            + json.dumps([0.5] * 75).encode()
            + b',"hand_left_keypoints_2d":[1,2,3]}]}',
            "expected 63",
        ),
    ],
)
def test_bad_files_are_rejected_with_the_file_and_the_reason(data, why):
    with pytest.raises(op.OpenPoseError, match=why) as err:
        op.parse_frame(data, "video/frame_000001_keypoints.json")
    assert "frame_000001_keypoints.json" in str(err.value)


def test_real_body25_file_without_hands(shared_data):
    folder = shared_data / "openpose/du_wohn_wo"
    index = op.index_frames(folder)
    assert len(index.numbers) == 175 and index.numbers[0] == 0 and index.numbers[-1] == 174
    kp, raw = op.read_frame(index.path(0))
    body = np.array(json.loads(raw)["people"][0]["pose_keypoints_2d"]).reshape(25, 3)
    assert np.allclose(kp[0, sk.NECK], body[1]) and np.allclose(kp[0, sk.LEYE], body[16])
    assert (kp[0, 10:] == 0).all()  # empty hand arrays


def test_real_file_with_hands_and_empty_frames(shared_data):
    index = op.index_frames(shared_data / "openpose/psl_webcam_session")
    assert len(index.numbers) == 240
    assert op.read_frame(index.path(61))[0].shape[0] == 0
    hands = op.read_frame(index.path(70))[0][0, 10:, 2]
    assert hands.max() > 0  # frames 64-90 have confident hands


def _same(got, want) -> bool:
    if isinstance(want, op.OpenPoseError):
        return isinstance(got, op.OpenPoseError) and str(got) == str(want)
    return isinstance(got, np.ndarray) and got.shape == want.shape and got.tobytes() == want.tobytes()


def _alone(data: bytes, name: str):
    try:
        return op.parse_frame(data, name)
    except op.OpenPoseError as exc:
        return exc


def test_real_files_take_the_fast_path_and_read_as_parse_frame_reads_them(shared_data):
    paths = sorted(str(p) for p in (shared_data / "openpose").glob("*/*_keypoints.json"))
    parsed, blobs = op.read_frames(paths)
    assert len(paths) == 415 and op.openpose_scan.scan(blobs).ok.all()  # OpenPose's own layout: none declined
    assert all(_same(got, _alone(data, p)) for got, data, p in zip(parsed, blobs, paths))
    assert sum(len(kp) for kp in parsed) == 413  # psl_webcam_session frames 61 and 235 have nobody


def test_fast_path_numbers_are_simdjsons_to_the_bit():
    # float32 ties (16777217, 16777219), the edges of the exact range (2^53 - 1, 10^+-22), OpenPose's own forms
    texts = ["0", "-0", "-0.0", "0.000", "1e0", "1E+2", "5e-3", "16777217", "16777219", "-9007199254740991", "0.1",
             "1e22", "1e-22", "123456789012345", "0.00000000000000001", "65504.0", "8.5e-21", "806.298",
             "0.806176", "1028.79", "12.5e1", "-7.25E-1"]  # fmt: skip
    numbers = [texts[k % len(texts)] for k in range(75)]
    neck = 3 * sk.OPENPOSE_BODY["BODY_25"][sk.NECK]
    numbers[neck : neck + 3] = ["-0", "-0.0", "0.25"]
    data = b'{"version":1.3,"people":[{"pose_keypoints_2d":[' + ",".join(numbers).encode() + b"]}]}"
    assert op.openpose_scan.scan([data]).ok.all()
    got = op.parse_frames([data], ["f"])[0]
    assert _same(got, op.parse_frame(data, "f"))
    assert not np.signbit(got[0, sk.NECK, 0]) and np.signbit(got[0, sk.NECK, 1])  # the integer 0, the float -0.0


def test_fast_path_declines_what_it_cannot_read_exactly_and_parse_frame_decides():
    body = ",".join(["1.5"] * 75)
    cases = {
        b"12345678901234567890": "too many digits to be exact",
        b"1e23": "a power of ten beyond 10^22",
        b"01": "a leading zero",
        b"1.": "no digit after the point",
        b"NaN": "not JSON",
    }
    for number, why in cases.items():
        data = b'{"people":[{"pose_keypoints_2d":[' + number + b"," + body[4:].encode() + b"]}]}"
        assert not op.openpose_scan.scan([data]).ok[0], why
        assert _same(op.parse_frames([data], ["f"])[0], _alone(data, "f")), why


def test_a_file_of_many_people_grows_the_rows(tmp_path):
    people = [{"pose_keypoints_2d": _body(25, k).ravel().round(3).tolist()} for k in range(40)]
    data = json.dumps({"version": 1.3, "people": people}).encode()
    found = op.openpose_scan.scan([data])
    assert found.ok.all() and len(found.rows) == 40
    kp = op.parse_frames([data], ["f"])[0]
    assert kp.shape == (40, 52, 3) and _same(kp, op.parse_frame(data, "f"))


def test_read_frames_reports_each_file_as_read_frame_does(tmp_path):
    good = tmp_path / "a_000000000000_keypoints.json"
    good.write_bytes(_frame([(_body(25), _body(21, 1), None)]))
    bad = tmp_path / "a_000000000001_keypoints.json"
    bad.write_bytes(b'{"people":[{"pose_keypoints_2d":[1,2,3]}]}')
    paths = [str(good), str(bad), str(tmp_path / "missing_keypoints.json"), str(tmp_path)]
    parsed, blobs = op.read_frames(paths)
    assert _same(parsed[0], op.read_frame(good)[0]) and blobs[0] == good.read_bytes()
    assert "expected 75" in str(parsed[1]) and str(bad) in str(parsed[1])
    for got, path in zip(parsed[2:], paths[2:]):
        with pytest.raises(op.OpenPoseError) as err:
            op.read_frame(path)
        assert isinstance(got, op.OpenPoseError) and str(got) == str(err.value)


def test_index_frames_takes_numbers_from_names_with_gaps(tmp_path):
    for n in (0, 1, 5, 12):
        (tmp_path / f"clip_{n:012d}_keypoints.json").write_bytes(b'{"people":[]}')
    (tmp_path / "notes.txt").write_text("x")
    (tmp_path / "cam2_frame7.json").write_bytes(b'{"people":[]}')
    index = op.index_frames(tmp_path)
    assert index.numbers.tolist() == [0, 1, 5, 12]
    assert list(index.between(1, 6)) == [1, 2]
    other = op.index_frames(tmp_path, "cam2_frame*.json")
    assert other.numbers.tolist() == [7]


def test_track_speaker_follows_the_neck_not_the_list_order():
    speaker = np.zeros((52, 3), np.float32)
    speaker[:, :2], speaker[:, 2] = [600, 300], 0.9
    other = np.zeros((52, 3), np.float32)
    other[:, :2], other[:, 2] = [100, 300], 0.5
    frames = []
    for f in range(6):
        s = speaker.copy()
        s[:, 0] += 5 * f
        frames.append(np.stack([other, s] if f % 2 else [s, other]))
    frames[3] = np.zeros((0, 52, 3), np.float32)
    frames[4] = np.stack([other, speaker * [1, 1, 0.1]])  # speaker barely confident: still the nearest
    out = op.track_speaker(frames)
    assert (out[3] == 0).all()
    assert np.all(out[[0, 1, 2, 4, 5], sk.NECK, 0] >= 600)


def test_two_files_with_one_frame_number_are_refused_naming_both(tmp_path):
    for n in (0, 1, 2):
        (tmp_path / f"clip_{n:012d}_keypoints.json").write_bytes(b'{"people":[]}')
    (tmp_path / "clip_1_keypoints.json").write_bytes(b'{"people":[]}')  # frame 1 again, unpadded
    with pytest.raises(op.FrameCollisionError) as err:
        op.index_frames(tmp_path)
    msg = str(err.value)
    assert err.value.code == "frame_number_collision" and isinstance(err.value, op.OpenPoseError)
    assert msg.startswith(str(tmp_path)) and "frame 1" in msg
    assert "clip_000000000001_keypoints.json" in msg and "clip_1_keypoints.json" in msg
    assert set(err.value.files) == {"clip_000000000001_keypoints.json", "clip_1_keypoints.json"}


def test_openpose_run_suffixes_under_a_broad_pattern_are_refused(tmp_path):
    """OpenPose names frames of a run `000000000000_keypoints_1.json`: under '*.json' the run number is last."""
    for n in range(4):
        for run in (1, 2):
            (tmp_path / f"{n:012d}_keypoints_{run}.json").write_bytes(b'{"people":[]}')
    with pytest.raises(op.FrameCollisionError, match="000000000000_keypoints_1.json.*000000000001_keypoints_1.json"):
        op.index_frames(tmp_path, "*.json")
    # a pattern whose literal suffix holds the run number reads one run, frames 0-3
    index = op.index_frames(tmp_path, "*_keypoints_2.json")
    assert index.numbers.tolist() == [0, 1, 2, 3] and index.names[3] == "000000000003_keypoints_2.json"


def test_colliding_frame_numbers_reject_the_video_in_ingest(tmp_path):
    import rawcorpus as rc
    from conftest import assert_valid
    from pats import Corpus
    from pats.extract import Settings
    from pats.ingest import ingest

    raw = tmp_path / "raw"
    rc.video(raw, "runs", 2.0, words=False)
    rc.video(raw, "clean", 2.0, words=False)
    folder = raw / "keypoints" / "runs"
    for i, f in enumerate(sorted(folder.iterdir())):  # as OpenPose names the frames of run 1
        f.rename(folder / f"{i:012d}_keypoints_1.json")
    rc.table(
        raw,
        [
            ("a", "alice", "train", "0.0", "1.0", "runs"),
            ("b", "alice", "train", "1.0", "2.0", "runs"),
            ("c", "alice", "train", "0.0", "2.0", "clean"),
        ],
        {"runs": 30, "clean": 30},
    )
    out = tmp_path / "out"
    ingest(raw, out, jobs=1, settings=Settings(pattern="*.json"))
    assert_valid(out)
    c = Corpus(out)
    status = dict(zip(c.manifest["interval_id"], c.manifest["status"]))
    assert status == {"a": "rejected", "b": "rejected", "c": "ok"}
    rej = c.rejects
    assert rej["interval_id"].tolist() == ["a", "b"]
    assert set(rej["code"]) == {"frame_number_collision"} and set(rej["action"]) == {"interval rejected"}
    assert set(rej["file"]) == {"keypoints/runs"} and set(rej["modality"]) == {"pose"}
    assert all("000000000000_keypoints_1.json" in r and "000000000001_keypoints_1.json" in r for r in rej["reason"])


def _evict(paths):
    for p in paths:
        fd = os.open(p, os.O_RDONLY)
        try:
            os.fsync(fd)
            os.posix_fadvise(fd, 0, 0, os.POSIX_FADV_DONTNEED)
        finally:
            os.close(fd)


@pytest.mark.skipif(not hasattr(os, "posix_fadvise"), reason="no posix_fadvise on this system")
def test_read_ahead_reads_uncached_files_into_the_cache_and_leaves_cached_ones_alone(tmp_path):
    body = _frame([(_body(25), _body(21, 1), _body(21, 2))])
    paths = [str(tmp_path / f"v_{i:012d}_keypoints.json") for i in range(2000)]
    for p in paths:
        with open(p, "wb") as f:
            f.write(body)
    _evict(paths)
    if op._cached(paths[0]):
        pytest.skip("this file system cannot tell which pages are cached (no RWF_NOWAIT)")
    with op.read_ahead(paths):
        assert "pats-read-ahead" in {t.name for t in threading.enumerate()}
        deadline = time.monotonic() + 10
        while not op._cached(paths[-1]) and time.monotonic() < deadline:
            time.sleep(0.01)  # the block has read nothing: the thread has the kernel read the files ahead of it
        assert op._cached(paths[-1])
        assert all(op.read_frame(p)[0].shape == (1, 52, 3) for p in paths)
    with op.read_ahead(paths):  # all cached now: nothing starts
        assert "pats-read-ahead" not in {t.name for t in threading.enumerate()}
        assert all(op.read_frame(p)[0].shape == (1, 52, 3) for p in paths[:10])
    with op.read_ahead([]):
        pass
    _evict(paths)
    with pytest.raises(RuntimeError, match="stop"), op.read_ahead(paths):
        raise RuntimeError("stop")  # the block fails: the thread is stopped and joined
    assert "pats-read-ahead" not in {t.name for t in threading.enumerate()}
