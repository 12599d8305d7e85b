import pytest
from click.testing import CliRunner

import rawcorpus as rc
from pats_cli.main import main


@pytest.mark.parametrize(
    "command",
    [[], ["ingest"], ["info"], ["synth"], ["split"], ["import"], ["export"], ["bench"], ["render"], ["validate"]],
)
def test_every_command_has_help_with_an_example(command):
    result = CliRunner().invoke(main, command + ["--help"])
    assert result.exit_code == 0 and "Example" in result.output and "pats " in result.output


def test_ingest_reports_bad_input_cleanly_and_strict_fails(tmp_path):
    runner = CliRunner()
    result = runner.invoke(main, ["ingest", str(tmp_path), str(tmp_path / "out")])
    assert result.exit_code == 1 and "no interval table" in result.output and "Traceback" not in result.output
    raw = tmp_path / "raw"
    rc.video(raw, "v1", 2.0)
    rc.table(raw, [("i1", "s", "train", "0", "1.5", "v1"), ("i1", "s", "train", "0", "1.5", "v1")], {"v1": 30})
    ok = runner.invoke(main, ["ingest", str(raw), str(tmp_path / "c"), "-j", "1"])
    assert ok.exit_code == 0 and "intervals ingested: 1" in ok.output and "duplicate_id" in ok.output
    assert runner.invoke(main, ["validate", str(tmp_path / "c")]).output.startswith("OK: 1 shards, 2 intervals")
    strict = runner.invoke(main, ["ingest", str(raw), str(tmp_path / "s"), "-j", "1", "--strict"])
    assert strict.exit_code == 1 and "is already used by row 0" in strict.output
    info = runner.invoke(main, ["info", str(tmp_path / "c")])
    assert info.exit_code == 0 and "duplicate_id: 1" in info.output and "train" in info.output


def test_bench_help_shows_the_protocol_option_with_an_example():
    result = CliRunner().invoke(main, ["bench", "--help"])
    assert result.exit_code == 0 and "--protocol [paper|official]" in result.output
    assert "pats bench --corpus corpus/ --speakers corden,lec_cosmic,oliver --protocol official" in result.output
