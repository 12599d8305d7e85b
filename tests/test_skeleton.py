import numpy as np

from pats import skeleton as sk


def test_joint_table_matches_pats_order():
    assert sk.N_JOINTS == 52 and sk.N_FEATURES == 104
    assert sk.JOINTS[:10] == (
        "Neck",
        "RShoulder",
        "RElbow",
        "RWrist",
        "LShoulder",
        "LElbow",
        "LWrist",
        "Nose",
        "REye",
        "LEye",
    )
    assert sk.JOINTS[10] == "LHandRoot" and sk.JOINTS[31] == "RHandRoot"
    assert sk.JOINTS[26] == "LHandRing4" and sk.JOINTS[51] == "RHandLittle4"


def test_parents_form_a_tree_rooted_at_the_neck():
    assert sk.PARENTS[0] == -1
    assert all(0 <= p < j for j, p in enumerate(sk.PARENTS) if j)
    assert sk.PARENTS[sk.LHAND_ROOT] == sk.LWRIST and sk.PARENTS[sk.RHAND_ROOT] == sk.RWRIST
    assert sk.PARENTS[11:15] == (10, 11, 12, 13) and sk.PARENTS[23:27] == (10, 23, 24, 25)


def test_mirror_is_an_involution_that_swaps_sides():
    m = np.array(sk.MIRROR)
    assert (m[m] == np.arange(52)).all()
    assert sk.MIRROR[sk.RSHOULDER] == sk.LSHOULDER and sk.MIRROR[sk.NECK] == sk.NECK
    assert sk.MIRROR[sk.LHAND_ROOT] == sk.RHAND_ROOT and sk.MIRROR[sk.NOSE] == sk.NOSE


def test_openpose_maps_and_subsets():
    assert sk.OPENPOSE_BODY["BODY_25"] == (1, 2, 3, 4, 5, 6, 7, 0, 15, 16)
    assert sk.OPENPOSE_BODY["COCO_18"] == (1, 2, 3, 4, 5, 6, 7, 0, 14, 15)
    assert len(sk.JOINTS_49) == 49 and 7 not in sk.JOINTS_49 and 0 in sk.JOINTS_49
    assert sk.feature_columns(sk.MIXSTAGE_MASK).tolist() == [0, 7, 8, 9, 52, 59, 60, 61]
