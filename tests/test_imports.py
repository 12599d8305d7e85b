"""`from pats import PATSDataset` loads what a training loop needs and nothing of the ingest stack."""

import json
import subprocess
import sys

import pytest

CHILD = r"""
import json, sys

def rss_mb():
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) / 1024 for line in f if line.startswith("VmRSS:"))

import torch
after_torch = rss_mb()
from pats import PATSDataset
print(json.dumps({"modules": sorted(sys.modules), "growth_mb": rss_mb() - after_torch}))
"""


@pytest.fixture(scope="module")
def child() -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_the_dataset_imports_neither_librosa_numba_nor_scipy(child):
    heavy = [m for m in child["modules"] if m.split(".")[0] in ("librosa", "numba", "scipy", "sklearn", "soundfile")]
    assert not heavy, f"from pats import PATSDataset imported {heavy[:10]}"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="resident memory read from /proc/self/status")
def test_the_dataset_import_adds_little_memory_to_torchs(child):
    assert child["growth_mb"] < 30, f"from pats import PATSDataset added {child['growth_mb']:.0f} MB after torch"


def test_setup_cfg_lists_every_package_and_installs_the_command_as_pats_cli():
    import configparser
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    cfg = configparser.ConfigParser()
    cfg.read(root / "setup.cfg")
    listed = set(cfg["options"]["packages"].split())
    folders = {".".join(p.parent.relative_to(root).parts) for p in (root / "pats").rglob("__init__.py")}
    assert listed - {"pats_cli"} == folders
    assert "pats_cli" in listed and cfg["options"]["package_dir"].split() == ["pats_cli", "=", "cli"]
    assert cfg["options.entry_points"]["console_scripts"].strip() == "pats = pats_cli.main:main"


def test_the_installed_command_is_importable_as_pats_cli_outside_the_checkout(tmp_path):
    out = subprocess.run(
        [sys.executable, "-c", "import pats_cli.main, importlib.util; print(importlib.util.find_spec('cli') is None)"],
        capture_output=True,
        text=True,
        check=True,
        cwd=tmp_path,
    )
    assert out.stdout.strip() == "True"


def test_prepare_loads_the_compiled_readers_and_librosas_lazy_parts_for_workers_to_inherit():
    child = r"""
import json, sys
from pats import audio, extract, openpose_scan, pose
kernels = (openpose_scan._scan, pose._fill_gaps, pose._fill_hand, audio._subframe_energy)
before = [len(k.signatures) for k in kernels], "librosa.util.utils" in sys.modules
extract.prepare()
print(json.dumps([before, ([len(k.signatures) for k in kernels], "librosa.util.utils" in sys.modules)]))
"""
    out = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, check=True)
    before, after = json.loads(out.stdout.strip().splitlines()[-1])
    assert before == [[0, 0, 0, 0], False] and after == [[1, 1, 1, 1], True]
