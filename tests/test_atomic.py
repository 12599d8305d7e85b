import os

import pytest

from pats import atomic


def test_a_file_appears_whole_or_not_at_all(tmp_path):
    path = tmp_path / "state.json"
    path.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic.replacing(path) as tmp:
            assert tmp == tmp_path / ".state.json.partial"
            tmp.write_text("half")
            raise RuntimeError("killed in the middle")
    assert path.read_text() == "old" and list(tmp_path.iterdir()) == [path]  # the old file, no partial left
    atomic.write_text("new", path)
    assert path.read_text() == "new" and list(tmp_path.iterdir()) == [path]


def test_writers_in_several_processes_get_names_of_their_own(tmp_path):
    path = tmp_path / "index.npz"
    assert atomic.partial_path(path, unique=True, suffix=".npz").name == f".index.npz.{os.getpid()}.partial.npz"


def test_a_checkpoint_is_written_atomically(tmp_path):
    from pats.models import build, checkpoint

    model = build("s2g", preset="cpu", n_speakers=1, seed=0)
    pt, js = checkpoint.save(model, tmp_path / "best")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([pt.name, js.name])
    again = checkpoint.load(tmp_path / "best")
    assert all((a == b).all() for a, b in zip(again.state_dict().values(), model.state_dict().values()))
