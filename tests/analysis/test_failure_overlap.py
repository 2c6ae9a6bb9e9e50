"""analysis/failure_overlap.py: which evaluation episodes fail in every run."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from analysis import failure_overlap
from marl_arms.config import EnvConfig

HEADER = "  seed  arm     @50%     @70%     @85%    @100%   other collided   cause  (errors in mm)"


def write_run(folder: Path, failed: list[int], episodes: int = 4, task: str = "cross") -> Path:
    """A run folder with a config.yaml and a --failures list of ``failed`` seeds."""
    folder.mkdir(parents=True)
    (folder / "config.yaml").write_text(yaml.safe_dump({"env": EnvConfig(task=task).to_dict()}))
    lines = [HEADER] + [f"{s:>6}    0    100.0     90.0     80.0     70.0     1.0       no blocked" for s in failed]
    lines += [f"{len(failed)} of {episodes} episodes failed; in 0 of them the other arm ended within 10 mm",
              "clearance over the last 30 % (median per episode; p10 / median / p90): failed 1 / 2 / 3 mm"]
    (folder / "failures.txt").write_text("\n".join(lines) + "\n")
    return folder / "failures.txt"


def test_lists_are_read_and_counted_per_episode(tmp_path: Path) -> None:
    a = write_run(tmp_path / "a", [10000, 10002])
    b = write_run(tmp_path / "b", [10002, 10003])
    seeds, total = failure_overlap.read_failures(a)
    assert seeds == {10000, 10002} and total == 4
    counts = failure_overlap.overlap([seeds, failure_overlap.read_failures(b)[0]], 10000, 4)
    assert counts.tolist() == [1, 0, 2, 1]


def test_report_gives_each_count_its_episodes_and_their_target_clearance() -> None:
    counts = np.array([0, 2, 2, 1])
    clearance = 0.02 + np.array([0.1, 0.005, 0.007, 0.05])
    lines = failure_overlap.report(counts, clearance, 0.02, 2).splitlines()
    assert lines[0].startswith("failed in 0 of 2 runs: 1 episodes") and "100 / 100 / 100 mm, 0 % within" in lines[0]
    assert lines[2].startswith("failed in 2 of 2 runs: 2 episodes") and "100 % within 10 mm" in lines[2]


def test_the_script_prints_one_line_per_count(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    a = write_run(tmp_path / "a", [10000, 10002])
    b = write_run(tmp_path / "b", [10002])
    assert failure_overlap.main([str(a), str(b)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split(":")[0] for line in out[:3]] == [f"failed in {k} of 2 runs" for k in range(3)]
    assert out[3] == "failed in every run: [10002]"
    assert out[2].startswith("failed in 2 of 2 runs: 1 episodes") and out[0].startswith("failed in 0 of 2 runs: 2 ")


def test_lists_of_other_episodes_or_envs_are_refused(tmp_path: Path) -> None:
    a = write_run(tmp_path / "a", [10000])
    with pytest.raises(SystemExit):
        failure_overlap.main([str(a), str(write_run(tmp_path / "b", [10000], episodes=5))])
    with pytest.raises(SystemExit):
        failure_overlap.main([str(a), str(write_run(tmp_path / "c", [10000], task="reach"))])
    with pytest.raises(SystemExit):
        failure_overlap.main([str(write_run(tmp_path / "d", [12000]))])
    not_a_list = tmp_path / "e.txt"
    not_a_list.write_text("hello\n")
    with pytest.raises(ValueError, match="not a collision_report.py --failures list"):
        failure_overlap.read_failures(not_a_list)
    short = write_run(tmp_path / "f", [10000, 10001])
    short.write_text(short.read_text().replace("2 of 4 episodes failed", "3 of 4 episodes failed"))
    with pytest.raises(ValueError, match="lists 2 failed episodes, its summary says 3"):
        failure_overlap.read_failures(short)
    track = write_run(tmp_path / "g", [10000], task="track")
    with pytest.raises(ValueError, match="target clearance needs one of"):
        failure_overlap.episode_env(track)


def test_references_are_tried_on_the_episodes_failed_in_every_run(tmp_path: Path, capsys: pytest.CaptureFixture
                                                                 ) -> None:
    config = EnvConfig(task="cross")
    # The IK reference behind the filter solves seed 10000 of the cross task and not 10052 (measured, 100 steps).
    assert failure_overlap.solved_by("ik", config, [10000, 10052]) == [10000]
    a = write_run(tmp_path / "a", [10000, 10001], episodes=3)
    b = write_run(tmp_path / "b", [10001], episodes=3)
    assert failure_overlap.main([str(a), str(b)]) == 0
    assert "failed in every run: [10001]" in capsys.readouterr().out
