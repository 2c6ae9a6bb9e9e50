"""The comparison's jobs: finished ones are skipped, interrupted ones resumed, and Ray runs them like the local
launcher."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import pytest

from trainers.compare import CompareSettings, jobs_of
from trainers.jobs import ROW_FILE, LocalLauncher, RayLauncher, job_state, read_curves, run_job, sittings_seconds

FAST = ["compile_env=false", "runner.torch_compile_mode=null", "torch_threads=1", "env.max_steps=20"]


def _jobs(out: Path, seeds: int = 1) -> list:
    settings = CompareSettings.quick(trainers=("mappo",), seeds=seeds, overrides=FAST)
    return jobs_of(settings, out)


def test_finished_jobs_are_skipped_and_interrupted_ones_resumed(tmp_path: Path) -> None:
    (job,) = _jobs(tmp_path)
    assert job_state(job) == "new"
    row = run_job(job)
    assert job_state(job) == "done" and run_job(job) == row  # read back, not retrained
    (Path(job.run_dir) / ROW_FILE).unlink()
    assert job_state(job) == "done"  # the committed copy under rows/ is enough
    Path(job.row_copy).unlink()  # as if the process died after training, before its row was written
    assert job_state(job) == "resume"
    earlier = sittings_seconds(job.run_dir)
    assert 0 < earlier <= row["train_seconds"]  # the first sitting's events span its iterations
    resumed = run_job(job)
    assert resumed["resumed"] and resumed["pos_error_mm_mean"] == row["pos_error_mm_mean"]  # same checkpoint
    assert resumed["train_seconds_earlier"] == earlier and resumed["train_seconds"] > earlier  # both sittings count


def _write_events(path: Path, events: list[tuple[float, int, float]]) -> None:
    """An event file of ``(wall time, iteration, final error)`` scalars, written with the wall times given."""
    from tensorboard.compat.proto.event_pb2 import Event
    from tensorboard.compat.proto.summary_pb2 import Summary
    from tensorboard.summary.writer.record_writer import RecordWriter

    with path.open("wb") as f:
        writer = RecordWriter(f)
        for wall_time, step, value in events:
            summary = Summary(value=[Summary.Value(tag="Metrics/final_pos_error_mm", simple_value=value)])
            writer.write(Event(wall_time=wall_time, step=step, summary=summary).SerializeToString())


def test_curves_of_a_resumed_run_leave_the_idle_gap_out(tmp_path: Path) -> None:
    _write_events(tmp_path / "events.out.tfevents.1000.host.1.0", [(1000.0, 0, 50.0), (1010.0, 1, 40.0),
                                                                  (1020.0, 2, 30.0)])
    # resumed an hour later from iteration 1's checkpoint: iteration 2 is redone
    _write_events(tmp_path / "events.out.tfevents.4600.host.2.0", [(4600.0, 2, 25.0), (4610.0, 3, 20.0)])
    curve = read_curves(tmp_path, per_iteration=100)["final_pos_error_mm"]
    assert curve["env_steps"] == [100.0, 200.0, 300.0, 400.0]
    assert curve["value"] == [50.0, 40.0, 25.0, 20.0]  # the redone iteration keeps its last value
    assert curve["wall_seconds"] == [0.0, 10.0, 20.0, 30.0]  # 20 s in the first sitting, 10 in the second
    assert sittings_seconds(tmp_path) == 30.0


def test_a_row_copy_survives_a_fresh_machine(tmp_path: Path) -> None:
    (job,) = _jobs(tmp_path)
    row = run_job(job)
    assert Path(job.row_copy).parent == tmp_path / "rows"
    shutil.rmtree(job.run_dir)  # runs/ is not kept in git: a fresh clone has only rows/
    assert job_state(job) == "done" and run_job(job) == row
    assert not Path(job.run_dir).exists()  # skipped, not retrained
    assert set(row["curves"]) == {"final_pos_error_mm", "collision_rate"}
    curve = row["curves"]["final_pos_error_mm"]
    assert curve["env_steps"][-1] == row["env_steps"] and len(curve["value"]) == len(curve["wall_seconds"]) > 0
    assert "filtered_pos_error_mm_mean" in row and "filtered_safety_filter_interventions" in row


def test_a_run_folder_of_another_config_is_refused(tmp_path: Path) -> None:
    (job,) = _jobs(tmp_path)
    run_job(job)
    (Path(job.run_dir) / ROW_FILE).unlink()
    Path(job.row_copy).unlink()
    other = replace(job, config={**job.config, "seed": 7})
    with pytest.raises(ValueError, match="another config"):
        job_state(other)


def test_bad_job_count_is_an_error() -> None:
    with pytest.raises(ValueError, match="--jobs must be an integer >= 1, got 0"):
        LocalLauncher(0)


@pytest.mark.slow
def test_ray_launcher_gives_the_local_launchers_rows(tmp_path: Path) -> None:
    ray = pytest.importorskip("ray")
    local = LocalLauncher(1).map(run_job, _jobs(tmp_path / "local", seeds=2))
    try:
        remote = RayLauncher(cpus_per_job=1, init_kwargs={"num_cpus": 2, "include_dashboard": False}).map(
            run_job, _jobs(tmp_path / "ray", seeds=2))
    finally:
        ray.shutdown()
    keys = ("pos_error_mm_mean", "pos_error_mm_p95", "collision_rate", "env_steps", "seed", "trainer")
    assert [{k: r[k] for k in keys} for r in remote] == [{k: r[k] for k in keys} for r in local]
    assert json.loads((Path(_jobs(tmp_path / "ray")[0].run_dir) / ROW_FILE).read_text())["row"]["seed"] == 0
