import numpy as np

from pats import alignment as al


def test_pose_frame_count_is_the_frames_in_half_open_interval():
    assert al.n_pose_frames(109 / 15) == 109  # the real PATS interval: 109 frames
    assert al.n_pose_frames(1.0) == 15 and al.n_pose_frames(1.01) == 16 and al.n_pose_frames(0.999) == 15
    assert al.n_pose_frames(0.0) == 0 and al.n_pose_frames(1 / 15) == 1


def test_frame_of_guards_round_off():
    # 7/15 * 15 is 6.999999999999999 in floating point: still frame 7.
    assert al.frame_of(7 / 15) == 7 and al.frame_of(0.2) == 3 and al.frame_of(0.1999) == 2


def test_word_frames_tile_the_interval_like_pats():
    s, e = al.word_frames(np.array([0.3, 0.5, 0.52, 3.0]), 50)
    assert s.tolist() == [0, 7, 7, 45] and e.tolist() == [7, 7, 45, 50]
    s, e = al.word_frames(np.array([-0.2, 9.0]), 20)  # a word past the end is clipped to T
    assert s.tolist() == [0, 20] and e.tolist() == [20, 20]
    assert al.word_frames(np.zeros(0), 10)[0].size == 0


def test_frame_tokens_repeat_ids_over_their_frames():
    s, e = al.word_frames(np.array([0.0, 0.2, 0.4]), 8)
    tokens = al.frame_tokens(np.array([5, 6, 7]), s, e, 8)
    assert tokens.tolist() == [5, 5, 5, 6, 6, 6, 7, 7]
    assert al.frame_tokens(np.zeros(0, int), *al.word_frames(np.zeros(0), 4), 4).tolist() == [0, 0, 0, 0]


def test_source_frame_range_has_one_frame_of_margin():
    assert al.source_frame_range(1.0, 2.0, 30.0) == (29, 61)
    assert al.source_frame_range(0.0, 1.0, 25.0) == (0, 26)


def test_source_frames_inside_are_the_half_open_interval():
    assert al.source_frames_inside(1.0, 2.0, 30.0) == (30, 60)
    assert al.source_frames_inside(0.5, 7.5, 29.97) == (15, 225)
