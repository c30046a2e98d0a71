"""The executor (lidar_nav_envs.cluster): completion order, errors, retries, atomic files and
storage; collection and the VAE sweep on it, in worker processes and on a local Ray cluster
(head and one worker node on this machine)."""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest
from budgets_for_tests import TINY_TD3
from jobs_for_tests import (
    KILL_MARKER,
    Step,
    experiment_task_killed_once,
    step,
    sweep_point_killed_once,
    visible_gpus,
)

from lidar_nav_envs import experiment
from lidar_nav_envs.cluster import (
    RAY_INSTALL_HINT,
    ClusterError,
    JobFailure,
    JobOutput,
    folder_files,
    run_jobs,
    write_files,
)
from lidar_nav_envs.datasets import collect, preset, read_manifest
from lidar_nav_envs.io import read_csv_rows
from lidar_nav_envs.rl import AgentConfig
from lidar_nav_envs.storage import Storage
from lidar_nav_envs.vae_sweep import plan_sweep, run_sweep
from lidar_nav_envs.vae_training import TrainingConfig

COLLECTION = preset("simple", rooms=8, trajectories_per_room=4, max_steps=10, seed=0)
"""A few hundred scans."""

TRAINING = TrainingConfig(model="range", epochs=2, batch_size=32, precision="fp32")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("data")
    collect(COLLECTION, folder)
    return folder


def sweep(dataset: Path, storage: Path | str, latent_dims=(4,), betas=(1.0, 3.0)):
    return plan_sweep(
        TRAINING,
        latent_dims=latent_dims,
        betas=betas,
        dataset=dataset,
        storage=str(storage),
        bench_max_scans=100,
        threads=1,
    )


# -- the executor on this machine ----------------------------------------------------------------


def test_the_pool_hands_outputs_over_in_completion_order(tmp_path):
    # The first job finishes only after the driver has received the second one's output, so
    # an executor that hands outputs over in submission order would wait forever (and fail).
    received = tmp_path / "second-received"
    jobs = [Step("first", wait_for=str(received)), Step("second")]
    order = []
    for output in run_jobs(step, jobs, workers=2, out=tmp_path / "out"):
        order.append(output.key)
        if output.key == "second":
            received.touch()
    assert order == ["second", "first"]
    assert (tmp_path / "out/steps/first.txt").read_text() == "first"
    assert (tmp_path / "out/steps/second.txt").read_text() == "second"


def test_in_this_process_the_tasks_run_in_order(tmp_path):
    outputs = list(run_jobs(step, [Step("b"), Step("a")], out=tmp_path))
    assert [output.key for output in outputs] == ["b", "a"]
    assert {output.summary["pid"] for output in outputs} == {os.getpid()}


def test_a_task_error_is_the_task_own_exception_and_finished_outputs_still_arrive(tmp_path):
    jobs = [Step("broken", error="room 3 is broken"), Step("fine")]
    received = []
    with pytest.raises(ValueError, match=r"^room 3 is broken$") as caught:
        for output in run_jobs(step, jobs, workers=2, out=tmp_path):
            received.append(output.key)
    assert isinstance(caught.value.__cause__, JobFailure)
    assert caught.value.__cause__.key == "broken"
    assert "room 3 is broken" in caught.value.__cause__.traceback_text
    assert received == ["fine"] and (tmp_path / "steps/fine.txt").exists()


def test_a_pool_whose_worker_was_killed_is_restarted_for_the_unfinished_tasks(tmp_path):
    marker = tmp_path / "killed"
    jobs = [Step("dies-once", kill_once=str(marker)), Step("other")]
    outputs = list(run_jobs(step, jobs, workers=2, out=tmp_path / "out"))
    assert marker.exists()  # the first attempt did die
    assert sorted(output.key for output in outputs) == ["dies-once", "other"]
    assert (tmp_path / "out/steps/dies-once.txt").exists()
    marker.unlink()
    with pytest.raises(ClusterError, match="died 1 times"):
        list(run_jobs(step, jobs, workers=2, retries=0))


def test_task_keys_and_outputs_are_checked():
    with pytest.raises(ValueError, match="repeated"):
        list(run_jobs(step, [Step("a"), Step("a")]))
    for path in ("/etc/passwd", "../outside.txt", "a/../../b", "", "a//b"):
        with pytest.raises(ValueError, match="relative path inside"):
            JobOutput("k", files={path: b""})
    with pytest.raises(TypeError, match="bytes"):
        JobOutput("k", files={"a.txt": "text"})


def test_the_driver_writes_files_atomically(tmp_path, monkeypatch):
    write_files(JobOutput("k", files={"a/b.json": b"old"}), tmp_path)

    def failing_replace(source, target):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(OSError, match="disk full"):
        write_files(JobOutput("k", files={"a/b.json": b"new"}), tmp_path)
    assert (tmp_path / "a/b.json").read_bytes() == b"old"
    assert os.listdir(tmp_path / "a") == ["b.json"]  # no temporary file left behind


def test_a_task_small_files_are_named_under_the_driver_folder(tmp_path):
    (tmp_path / "run").mkdir()
    (tmp_path / "run/log.csv").write_text("epoch\n0\n")
    files = folder_files(tmp_path / "run", ["log.csv", "not-written.png"], under="a/seed-1")
    assert files == {"a/seed-1/log.csv": b"epoch\n0\n"}
    write_files(JobOutput("a/seed-1", files=files), tmp_path / "out")
    assert (tmp_path / "out/a/seed-1/log.csv").read_text() == "epoch\n0\n"


def test_without_ray_an_address_names_the_extra_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(ImportError, match=re.escape(RAY_INSTALL_HINT)):
        list(run_jobs(step, [Step("a")], ray_address="auto"))


def test_an_unreachable_ray_address_is_one_clear_error():
    ray = pytest.importorskip("ray")
    assert not ray.is_initialized()
    with socket.socket() as probe:  # a port nothing listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    with pytest.raises(ClusterError, match=rf"127.0.0.1:{port}.*ray start --head") as caught:
        list(run_jobs(step, [Step("a")], ray_address=f"127.0.0.1:{port}"))
    assert "\n" not in str(caught.value)


def test_importing_the_executor_and_the_sweep_imports_neither_ray_nor_torch():
    code = (
        "import sys, lidar_nav_envs.cluster, lidar_nav_envs.storage, lidar_nav_envs.vae_sweep; "
        "print(sorted({'ray', 'torch', 'fsspec'} & set(sys.modules)))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"


# -- storage --------------------------------------------------------------------------------------


def test_storage_tells_shared_folders_from_object_stores(tmp_path):
    assert Storage(str(tmp_path)).shared_path == tmp_path
    assert Storage(f"file://{tmp_path}").shared_path == tmp_path
    assert Storage(f"file://{tmp_path}").location("run/a") == str(tmp_path / "run/a")
    assert Storage("relative/folder").uri == str(Path.cwd() / "relative/folder")
    for url in ("s3://bucket/sweep", "memory://sweep", "simplecache::s3://bucket/x"):
        assert Storage(url).shared_path is None
    assert Storage("s3://bucket/sweep/").location("p/run") == "s3://bucket/sweep/p/run"
    with pytest.raises(ValueError, match="relative path inside"):
        Storage(str(tmp_path)).location("../elsewhere")
    with pytest.raises(ValueError, match="path or a URL"):
        Storage("  ")


def test_a_training_run_in_an_object_store_workspace_resumes_as_if_uninterrupted(dataset, tmp_path):
    pytest.importorskip("torch")
    pytest.importorskip("fsspec")
    import torch

    from lidar_nav_envs.vae_training import load_checkpoint, train_vae

    torch.set_num_threads(1)
    whole = TrainingConfig(model="range", latent_dim=4, epochs=3, precision="fp32")
    storage = Storage(f"memory://{tmp_path.name}")
    uploads = []
    with storage.workspace("point") as workspace:
        scratch = workspace.folder
        train_vae(
            TrainingConfig(model="range", latent_dim=4, epochs=1, precision="fp32"),
            dataset,
            workspace.folder / "run",
            on_checkpoint=lambda: (workspace.save(), uploads.append(1)),
        )
    assert uploads and not scratch.exists()  # uploaded at checkpoints; the scratch copy is gone
    with storage.workspace("point") as workspace:
        assert workspace.folder != scratch
        resumed = train_vae(whole, dataset, workspace.folder / "run", resume=True)
        resumed_state = load_checkpoint(workspace.folder / "run/checkpoint.pt")
        resumed_log = read_csv_rows(workspace.folder / "run/log.csv")
    straight = train_vae(whole, dataset, tmp_path / "straight")
    straight_state = load_checkpoint(tmp_path / "straight/checkpoint.pt")
    assert resumed.images_seen == straight.images_seen
    for key, value in straight_state["model"].items():
        assert torch.equal(resumed_state["model"][key], value), key

    def losses(rows):
        return [{k: v for k, v in row.items() if k != "images_per_s"} for row in rows]

    assert losses(resumed_log) == losses(read_csv_rows(tmp_path / "straight/log.csv"))


def test_sweep_command_trains_exports_and_benchmarks_and_a_rerun_skips_finished_points(
    dataset, tmp_path, capsys
):
    pytest.importorskip("torch")
    from lidar_nav_envs.cli import main

    argv = [
        "sweep-vae", "--dataset", str(dataset), "--out", str(tmp_path / "sweep"), "--model",
        "range", "--latent-dim", "4", "--beta", "1", "--epochs", "1", "--precision", "fp32",
        "--bench-max-scans", "50", "--threads", "1",
    ]  # fmt: skip
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "finished range-vae-k4-beta1: validation -ELBO" in out
    (row,) = json.loads((tmp_path / "sweep/sweep.json").read_text())["points"]
    assert row["name"] == "range-vae-k4-beta1" and row["images_seen"] > 0 and row["mse"] > 0
    assert (
        tmp_path / "sweep/storage/range-vae-k4-beta1/model/range-vae-k4-beta1.safetensors"
    ).is_file()
    results = json.loads(
        (tmp_path / "sweep/points/range-vae-k4-beta1/benchmark/results.json").read_text()
    )
    assert results["encoders"][0]["mse"]["mean"] == row["mse"]
    assert main(argv) == 0
    assert "finished" not in capsys.readouterr().out  # nothing ran again


ORACLE = {"observation": "oracle", "encoder": None}
SETUPS = {"oracle": ORACLE, "oracle-blind": {**ORACLE, "target_in_scan": False}}
AGENT = AgentConfig(**{**TINY_TD3, "total_steps": 200})
"""Two batched-engine setups (two jobs), two seeds each, two epochs."""


def curves(folder: Path) -> list[dict[str, str]]:
    return read_csv_rows(folder / "curves.csv")


def test_experiment_trains_in_storage_and_its_folder_holds_every_result(tmp_path):
    pytest.importorskip("torch")
    finished = []
    storage = tmp_path / "storage"
    run = dict(setups=SETUPS, seeds=(0, 1), base=AGENT, progress=False)
    summary = experiment.run_experiment(
        tmp_path / "out", workers=2, storage=str(storage), on_result=finished.append, **run
    )
    assert sorted(r["setup"] for r in finished) == ["oracle", "oracle-blind"]
    assert all(r["seeds"] == [0, 1] and len(r["final_success_rates"]) == 2 for r in finished)
    out = tmp_path / "out"
    for setup in SETUPS:
        for seed in (0, 1):
            for name in ("config.json", "evaluations.csv", "references.json"):
                assert (out / setup / f"seed-{seed}" / name).is_file(), (setup, seed, name)
        assert (out / setup / "engine-seeds-0-1/engine.json").is_file()
        assert (storage / setup / "engine-seeds-0-1/checkpoint.safetensors").is_file()
    assert not list(out.rglob("checkpoint.*"))  # large artefacts stay in the storage
    assert len(curves(out)) == 2 * 2 * 2  # setups x seeds x epochs

    shutil.rmtree(storage)  # a re-run finds every job finished in the driver's folder
    again = experiment.run_experiment(out, storage=str(storage), **run)
    assert not storage.exists() and again == summary

    # In this process, training in the experiment folder itself: the same curves.
    experiment.run_experiment(tmp_path / "here", workers=1, **run)
    assert curves(tmp_path / "here") == curves(out)
    assert list((tmp_path / "here").rglob("checkpoint.safetensors"))


# -- a local Ray cluster: a head and one worker node, one CPU each --------------------------------


@pytest.fixture(scope="module")
def ray_cluster():
    pytest.importorskip("ray")
    import jobs_for_tests
    import ray
    from ray.cluster_utils import Cluster

    ray.cloudpickle.register_pickle_by_value(jobs_for_tests)  # test jobs travel with the call
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    cluster.add_node(num_cpus=1, num_gpus=1)  # a GPU only declared: Ray schedules by count
    try:
        yield cluster
    finally:
        cluster.shutdown()


@pytest.mark.slow
def test_ray_tasks_see_a_gpu_only_when_they_ask_for_one(ray_cluster):
    def gpus(**options):
        (output,) = run_jobs(visible_gpus, [Step("a")], ray_address=ray_cluster.address, **options)
        return output.summary["gpus"]

    assert gpus(gpus_per_job=1) == "0"
    # A job that asks for none sees none: Ray empties the variable on a node with GPUs.
    assert gpus() in (None, "")
    with pytest.raises(ValueError, match="gpus_per_job"):
        gpus(gpus_per_job=-1)


@pytest.mark.slow
def test_collection_on_ray_equals_the_local_pool(ray_cluster, tmp_path):
    collect(COLLECTION, tmp_path / "pool", workers=2)
    collect(COLLECTION, tmp_path / "ray", ray_address=ray_cluster.address)
    pool, on_ray = read_manifest(tmp_path / "pool"), read_manifest(tmp_path / "ray")
    assert on_ray["complete"] and on_ray == pool
    for entry in on_ray["shards"].values():
        ray_file, pool_file = tmp_path / "ray" / entry["file"], tmp_path / "pool" / entry["file"]
        assert ray_file.read_bytes() == pool_file.read_bytes()


@pytest.mark.slow
def test_sweep_on_ray_with_a_killed_worker_equals_the_local_pool(ray_cluster, dataset, tmp_path):
    pool_rows = run_sweep(sweep(dataset, tmp_path / "pool-storage"), tmp_path / "pool", workers=2)

    storage = tmp_path / "ray-storage"  # the driver never reads it
    points = sweep(dataset, storage)
    finished = [
        output.key
        for output in run_jobs(
            sweep_point_killed_once, points, ray_address=ray_cluster.address, out=tmp_path / "ray"
        )
    ]
    assert sorted(finished) == sorted(point.key for point in points)
    killed_logs = {p.key: read_csv_rows(storage / p.key / KILL_MARKER) for p in points}
    shutil.rmtree(storage)
    # A re-run finds every point finished in the driver's folder: it runs nothing (it would
    # have to recreate the storage) and writes the table from that folder alone.
    ray_rows = run_sweep(points, tmp_path / "ray")
    assert not storage.exists()

    def comparable(row):
        return {k: v for k, v in row.items() if k != "weights"}

    assert [comparable(r) for r in ray_rows] == [comparable(r) for r in pool_rows]
    assert json.loads((tmp_path / "ray/sweep.json").read_text())["points"] == ray_rows
    for point in points:
        folder = tmp_path / "ray/points" / point.key
        for name in ("point.json", "model.json", "benchmark/results.json", "benchmark/results.md"):
            assert (folder / name).is_file(), name
        log = read_csv_rows(folder / "log.csv")
        pool_log = read_csv_rows(tmp_path / "pool/points" / point.key / "log.csv")
        # The curve continues where the killed attempt's checkpoint was: its first epoch is the
        # row written before the kill (throughput included), the rest equals an unbroken run.
        assert len(killed_logs[point.key]) == 1 and log[0] == killed_logs[point.key][0]
        assert [row["validation_loss"] for row in log] == [
            row["validation_loss"] for row in pool_log
        ]
    assert (tmp_path / "ray/sweep.md").read_text().count("| range-vae-k4-beta") == 2


@pytest.mark.slow
def test_experiment_on_ray_equals_the_local_pool_and_a_killed_task_continues_its_curve(
    ray_cluster, tmp_path
):
    pytest.importorskip("torch")
    run = dict(setups=SETUPS, seeds=(0, 1), base=replace(AGENT, total_steps=400), progress=False)
    experiment.run_experiment(tmp_path / "pool", workers=2, **run)
    experiment.run_experiment(
        tmp_path / "ray", ray_address=ray_cluster.address, storage=str(tmp_path / "s"), **run
    )
    assert curves(tmp_path / "ray") == curves(tmp_path / "pool")

    storage = tmp_path / "killed-storage"  # the driver never reads it
    out = tmp_path / "killed"
    jobs = experiment.plan(SETUPS, (0, 1), run["base"], out, storage=str(storage))
    finished = list(
        run_jobs(experiment_task_killed_once, jobs, ray_address=ray_cluster.address, out=out)
    )
    assert sorted(output.key for output in finished) == sorted(job.key for job in jobs)
    killed = {
        (setup, seed): read_csv_rows(storage / setup / f"seed-{seed}" / KILL_MARKER)
        for setup in SETUPS
        for seed in (0, 1)
    }
    shutil.rmtree(storage)
    experiment.run_experiment(out, ray_address=ray_cluster.address, storage=str(storage), **run)
    assert not storage.exists()  # every job was finished: nothing ran again
    for (setup, seed), rows in killed.items():
        log = read_csv_rows(out / setup / f"seed-{seed}" / "evaluations.csv")
        # The curve continues where the killed attempt's checkpoint was: its first half is the
        # rows written before the kill, timings included (a resumed engine restarts its
        # episodes, so the second half is not the uninterrupted run's).
        assert len(rows) == 2 and log[:2] == rows
        assert [int(row["steps"]) for row in log] == [100, 200, 300, 400]
