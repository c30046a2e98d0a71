"""VAE training: logs, exact resume, clear errors, export to bundled form."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from lidar_nav_envs import pretrained  # noqa: E402
from lidar_nav_envs.datasets import collect, load_split, preset, split_size  # noqa: E402
from lidar_nav_envs.vae_training import (  # noqa: E402
    RunError,
    TrainingConfig,
    export_pretrained,
    train_vae,
    trained_model,
)

RANGE = TrainingConfig(
    model="range",
    latent_dim=4,
    epochs=2,
    batch_size=8,
    precision="fp32",
    validation_scans=16,
    checkpoint_every=1,
)

TINY_IMAGE = TrainingConfig(
    model="image", latent_dim=4, epochs=1, max_images=4, batch_size=2, precision="fp32"
)
"""Four images of the paper's image VAE: enough to check that an option trains and is kept."""


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    folder = tmp_path_factory.mktemp("data")
    collect(preset("simple", rooms=5, trajectories_per_room=2, max_steps=6, seed=0), folder)
    return folder


@pytest.fixture(autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


class Stop(Exception):
    pass


def stopping_bar(after):
    class Bar:
        def __init__(self, total, done):
            self.count = 0

        def update(self, n):
            self.count += n
            if self.count == after:
                raise Stop

        def set_postfix(self, **values):
            pass

        def close(self):
            pass

    return Bar


def test_training_logs_each_epoch_and_loss_falls(dataset, tmp_path):
    result = train_vae(RANGE, dataset, tmp_path / "run")
    rows = (tmp_path / "run" / "log.csv").read_text().splitlines()
    assert len(rows) == 3 and rows[0].startswith("epoch,images_seen,train_loss")
    first, last = (float(r.split(",")[2]) for r in (rows[1], rows[2]))
    assert last < first
    assert result.epochs_done == 2 and np.isfinite(result.final_validation_loss)


def test_resume_equals_an_uninterrupted_run(dataset, tmp_path):
    train_vae(RANGE, dataset, tmp_path / "whole")
    with pytest.raises(Stop):
        train_vae(RANGE, dataset, tmp_path / "parts", progress=stopping_bar(5))
    train_vae(RANGE, dataset, tmp_path / "parts", resume=True)
    whole, _, _ = trained_model(tmp_path / "whole")
    parts, _, position = trained_model(tmp_path / "parts")
    assert position["epoch"] == 2
    for (name, a), (_, b) in zip(
        whole.state_dict().items(), parts.state_dict().items(), strict=True
    ):
        assert torch.equal(a, b), name

    def losses(run):  # every column but the last (images/s, a timing)
        lines = (tmp_path / run / "log.csv").read_text().splitlines()
        return [line.rsplit(",", 1)[0] for line in lines]

    assert losses("whole") == losses("parts")


def test_a_run_stopped_while_logging_an_epoch_resumes_with_the_whole_log(
    dataset, tmp_path, monkeypatch
):
    # The epoch's checkpoint comes after its log row: stopped in between, the run resumes
    # before the epoch's end and logs it again (it used to resume after it, without its row).
    from lidar_nav_envs.vae_training import loop

    train_vae(RANGE, dataset, tmp_path / "whole")
    write_log = loop.write_csv_rows
    logs = []

    def stop_instead_of_logging(*args, **kwargs):
        logs.append(1)
        raise Stop

    monkeypatch.setattr(loop, "write_csv_rows", stop_instead_of_logging)
    with pytest.raises(Stop):
        train_vae(RANGE, dataset, tmp_path / "parts")
    monkeypatch.setattr(loop, "write_csv_rows", write_log)
    train_vae(RANGE, dataset, tmp_path / "parts", resume=True)

    def losses(run):  # every column but the last (images/s, a timing)
        lines = (tmp_path / run / "log.csv").read_text().splitlines()
        return [line.rsplit(",", 1)[0] for line in lines]

    assert logs == [1] and losses("whole") == losses("parts")


def test_image_budget_stops_within_an_epoch(dataset, tmp_path):
    config = TrainingConfig(
        model="image", latent_dim=4, epochs=3, max_images=4, batch_size=2, validation_scans=2
    )
    result = train_vae(config, dataset, tmp_path / "run")
    assert result.images_seen == 4 and result.epochs_done == 0


def test_run_folder_errors_are_clear(dataset, tmp_path):
    train_vae(RANGE, dataset, tmp_path / "run")
    with pytest.raises(RunError, match="not empty"):
        train_vae(RANGE, dataset, tmp_path / "run")
    with pytest.raises(RunError, match="another configuration"):
        train_vae(
            TrainingConfig(model="range", latent_dim=8, epochs=1, precision="fp32"),
            dataset,
            tmp_path / "run",
            resume=True,
        )
    with pytest.raises(RunError, match="nothing to resume"):
        train_vae(RANGE, dataset, tmp_path / "new", resume=True)
    (tmp_path / "run" / "checkpoint.pt").write_bytes(b"garbage")
    with pytest.raises(RunError, match=r"checkpoint\.pt"):
        train_vae(RANGE, dataset, tmp_path / "run", resume=True)


def test_bad_training_config_names_the_field():
    with pytest.raises(ValueError, match="model"):
        TrainingConfig(model="resnet")
    with pytest.raises(ValueError, match=r"TrainingConfig\.batch_size"):
        TrainingConfig(batch_size=0)


def test_export_round_trip_float16_latents_match_float32(dataset, tmp_path, monkeypatch):
    import lidar_nav_envs.pretrained as pretrained

    train_vae(RANGE, dataset, tmp_path / "run")
    export_pretrained(tmp_path / "run", "tiny-range", tmp_path / "bundle")
    monkeypatch.setattr(pretrained, "_folder", lambda: tmp_path / "bundle")
    assert pretrained.list_models() == ["tiny-range"]
    meta = pretrained.metadata("tiny-range")
    assert meta["training"]["images_seen"] > 0 and meta["weights"]["dtype"] == "float16"
    loaded = pretrained.load("tiny-range")
    original, _, _ = trained_model(tmp_path / "run")
    scans = torch.from_numpy(
        np.random.default_rng(0).uniform(0.3, 9.0, (5, 1080)).astype(np.float32)
    )
    with torch.no_grad():
        a, _ = original.encode(scans)
        b, _ = loaded.encode(scans)
    np.testing.assert_allclose(a.numpy(), b.numpy(), atol=2e-2, rtol=2e-2)
    monkeypatch.undo()  # the bundled folder again: an exported model loads from its own folder
    from_folder = pretrained.load("tiny-range", folder=tmp_path / "bundle")
    for key, value in loaded.state_dict().items():
        assert torch.equal(from_folder.state_dict()[key], value), key
    with pytest.raises(pretrained.PretrainedError, match="no model 'other' exported"):
        pretrained.load("other", folder=tmp_path / "bundle")


def test_resume_may_extend_the_budget(dataset, tmp_path):
    short = TrainingConfig(**{**RANGE.__dict__, "epochs": 1})
    train_vae(short, dataset, tmp_path / "run")
    result = train_vae(RANGE, dataset, tmp_path / "run", resume=True)  # epochs 1 -> 2
    assert result.epochs_done == 2
    train_vae(RANGE, dataset, tmp_path / "whole")
    extended, _, _ = trained_model(tmp_path / "run")
    whole, _, _ = trained_model(tmp_path / "whole")
    for a, b in zip(extended.state_dict().values(), whole.state_dict().values(), strict=True):
        assert torch.equal(a, b)


def test_resuming_a_finished_run_reports_its_last_losses(dataset, tmp_path):
    from dataclasses import replace

    config = replace(RANGE, epochs=1, max_images=16)
    done = train_vae(config, dataset, tmp_path / "run")
    again = train_vae(config, dataset, tmp_path / "run", resume=True)  # nothing left to train
    assert again.images_seen == done.images_seen
    assert again.final_validation_loss == pytest.approx(done.final_validation_loss, rel=1e-5)
    assert again.final_train_loss == pytest.approx(done.final_train_loss, rel=1e-5)
    assert again.images_per_second == 0


def test_init_from_a_run_starts_from_its_weights_and_snapshots_trace_training(dataset, tmp_path):
    from dataclasses import replace

    from lidar_nav_envs.vae_training import list_snapshots, snapshot_model

    first = tmp_path / "first"
    train_vae(replace(RANGE, epochs=1), dataset, first)
    source, _, _ = trained_model(first)
    config = replace(RANGE, epochs=1, max_images=16, init_from=str(first), snapshot_every_images=8)
    second = tmp_path / "second"
    # No training step at all would leave the weights equal: check the load itself first.
    from lidar_nav_envs.vae_training import build_for
    from lidar_nav_envs.vae_training.run_folder import load_initial_weights

    fresh = build_for(config, {"num_beams": 1080, "max_range": 10.0, "fov_deg": 360.0})
    load_initial_weights(fresh, str(first))
    for key, value in source.state_dict().items():
        assert torch.equal(fresh.state_dict()[key], value), key
    # a model export-vae wrote (FOLDER/NAME or NAME.json) starts a run from its weights, the
    # run's rounded to the export's float16
    export_pretrained(first, "first", tmp_path / "exported")
    for spec in ("exported/first", "exported/first.json"):
        from_export = build_for(config, {"num_beams": 1080, "max_range": 10.0, "fov_deg": 360.0})
        load_initial_weights(from_export, str(tmp_path / spec))
        for key, value in source.state_dict().items():
            loaded = from_export.state_dict()[key]
            if value.is_floating_point():
                assert torch.equal(loaded, value.half().float()), (spec, key)
            else:
                assert torch.equal(loaded, value), (spec, key)
    train_vae(config, dataset, second)
    snapshots = list_snapshots(second)
    assert [n for n, _ in snapshots] == [8, 16]
    at_8 = snapshot_model(second, 8).state_dict()
    at_16 = snapshot_model(second, 16).state_dict()
    final, _, _ = trained_model(second)
    weight = "encoder.1.weight"
    assert not torch.equal(at_8[weight], at_16[weight])
    assert torch.equal(at_16[weight], final.state_dict()[weight])
    with pytest.raises(RunError, match="no snapshot after 9 images"):
        snapshot_model(second, 9)


def test_init_from_refuses_unknown_names_and_other_architectures(dataset, tmp_path):
    from dataclasses import replace

    with pytest.raises(RunError, match="neither a run folder, an exported model nor a bundled"):
        train_vae(replace(RANGE, init_from="no-such-model"), dataset, tmp_path / "a")
    with pytest.raises(RunError, match="choose matching"):
        train_vae(replace(RANGE, init_from="range-vae-simple-k16"), dataset, tmp_path / "b")
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_small_object_weights_mark_the_pole_beams_and_pixels(dataset):
    from lidar_nav_envs.datasets import load_split
    from lidar_nav_envs.vae_training.batches import Inputs

    train = load_split(dataset, "train")
    ranges = train.ranges[:8]
    for model in ("range", "image"):
        inputs = Inputs(TrainingConfig(model=model), train)
        assert inputs.weights(ranges, 1.0) is None  # the paper's ELBO: no weights at all
        weights = inputs.weights(ranges, 20.0)
        assert tuple(weights.shape) == tuple(inputs(ranges).shape)
        assert set(torch.unique(weights).tolist()) == {1.0, 20.0}
        if model == "image":  # weighted pixels are occupied pixels of the true image
            assert bool((inputs(ranges)[weights == 20.0] == 1.0).all())


def test_weighted_likelihood_scales_the_marked_terms():
    from lidar_nav_envs.models import RangeVAE, negative_elbo

    torch.manual_seed(0)
    model = RangeVAE(latent_dim=4, num_beams=72)
    x = torch.rand(3, 72) * 5 + 1
    plain, parts = negative_elbo(model, x, generator=torch.Generator().manual_seed(1))
    ones, _ = negative_elbo(
        model, x, generator=torch.Generator().manual_seed(1), weights=torch.ones(3, 72)
    )
    _, twice_parts = negative_elbo(
        model, x, generator=torch.Generator().manual_seed(1), weights=torch.full((3, 72), 2.0)
    )
    assert torch.allclose(plain, ones)
    assert torch.allclose(twice_parts.reconstruction, 2 * parts.reconstruction)
    assert torch.allclose(twice_parts.kl, parts.kl)


def test_base_rate_bias_starts_every_pixel_near_the_images_occupancy(dataset, tmp_path):
    from lidar_nav_envs.datasets import load_split
    from lidar_nav_envs.models import ImageVAE
    from lidar_nav_envs.vae_training.batches import Inputs

    train = load_split(dataset, "train")
    inputs = Inputs(TrainingConfig(model="image"), train)
    rate = inputs.base_rate(train.ranges[:8])
    assert rate == pytest.approx(float(inputs(train.ranges[:8]).mean()), rel=1e-6)
    assert 1e-4 < rate < 0.05  # a room image is mostly free space
    torch.manual_seed(0)
    model = ImageVAE(latent_dim=4)
    with torch.no_grad():
        before = model.reconstruction_probabilities(torch.zeros(2, 4)).mean().item()
        model.set_output_base_rate(rate)
        after = model.reconstruction_probabilities(torch.randn(2, 4)).mean().item()
    assert before == pytest.approx(0.5, abs=0.05)  # torch's initialisation
    assert after == pytest.approx(rate, rel=0.5)
    with pytest.raises(ValueError, match=r"in \(0, 1\)"):
        model.set_output_base_rate(0.0)


def test_base_rate_bias_is_refused_where_it_has_no_meaning():
    with pytest.raises(ValueError, match="'range' model has none"):
        TrainingConfig(model="range", base_rate_bias=True)
    with pytest.raises(ValueError, match="fresh decoder"):
        TrainingConfig(model="image", base_rate_bias=True, init_from="image-vae-simple-k16")
    with pytest.raises(ValueError, match="must be a bool"):
        TrainingConfig(model="image", base_rate_bias="yes")


def test_run_recorded_before_a_field_existed_resumes_with_its_default(dataset, tmp_path):
    import json
    from dataclasses import replace

    train_vae(TrainingConfig(**{**RANGE.__dict__, "epochs": 1}), dataset, tmp_path / "run")
    path = tmp_path / "run" / "config.json"
    record = json.loads(path.read_text())
    del record["training"]["base_rate_bias"]  # as runs recorded it before the field existed
    path.write_text(json.dumps(record))
    assert train_vae(RANGE, dataset, tmp_path / "run", resume=True).epochs_done == 2
    with pytest.raises(RunError):  # a field that differs from its default still must match
        train_vae(replace(RANGE, beta=0.5), dataset, tmp_path / "run", resume=True)


def test_snapshots_load_without_the_checkpoint_and_missing_files_are_named(dataset, tmp_path):
    from dataclasses import replace

    from lidar_nav_envs.vae_training import snapshot_model

    run = tmp_path / "run"
    train_vae(replace(RANGE, epochs=1, max_images=16, snapshot_every_images=8), dataset, run)
    final, _, _ = trained_model(run)
    (run / "checkpoint.pt").unlink()  # e.g. a copy of a run's snapshots alone
    at_16 = snapshot_model(run, 16).state_dict()
    for key, value in final.state_dict().items():
        assert torch.equal(at_16[key], value), key
    with pytest.raises(RunError, match=r"has no checkpoint\.pt"):
        trained_model(run)
    with pytest.raises(RunError, match=r"has no config\.json"):
        trained_model(tmp_path)


def test_a_stop_request_checkpoints_after_the_batch_and_the_resumed_run_is_the_same(
    dataset, tmp_path
):
    """SIGTERM / Ctrl-C (``stop_on_signals``) between periodic checkpoints loses nothing."""
    import signal
    from dataclasses import replace

    from lidar_nav_envs.stopping import Stopped, StopRequest

    config = replace(RANGE, checkpoint_every=1000)  # no periodic checkpoint before the stop
    train_vae(config, dataset, tmp_path / "whole")
    stop = StopRequest()

    class AskToStopAfterThreeBatches:
        def __init__(self, total, done):
            self.count = 0

        def update(self, n):
            self.count += n
            if self.count == 3:
                stop.signal = signal.SIGTERM

        def set_postfix(self, **values):
            pass

        def close(self):
            pass

    with pytest.raises(Stopped, match=r"SIGTERM after 24 images .*--resume") as stopped:
        train_vae(
            config, dataset, tmp_path / "parts", progress=AskToStopAfterThreeBatches, stop=stop
        )
    assert stopped.value.signal == signal.SIGTERM
    _, _, position = trained_model(tmp_path / "parts")
    assert (position["epoch"], position["batch"], position["images_seen"]) == (0, 3, 24)
    train_vae(config, dataset, tmp_path / "parts", resume=True)
    whole, _, _ = trained_model(tmp_path / "whole")
    parts, _, _ = trained_model(tmp_path / "parts")
    for (name, a), (_, b) in zip(
        whole.state_dict().items(), parts.state_dict().items(), strict=True
    ):
        assert torch.equal(a, b), name


@pytest.mark.parametrize(
    ("option", "value", "refusal"),
    [
        ("soft_target_px", 2.0, "soft_target_px softens the image VAE"),
        ("focal_gamma", 2.0, "focal_gamma reweights the image VAE"),
    ],
)
def test_an_image_loss_option_is_for_the_image_vae_and_reaches_the_sidecar(
    option, value, refusal, dataset, tmp_path
):
    with pytest.raises(ValueError, match=refusal):
        TrainingConfig(model="range", **{option: value})
    with pytest.raises(ValueError, match=option):
        TrainingConfig(**{option: -1.0})
    config = dataclasses.replace(
        TINY_IMAGE, small_object_weight=5.0, kl_warmup_images=8, **{option: value}
    )
    result = train_vae(config, dataset, tmp_path / "run")
    assert result.images_seen == 4 and np.isfinite(result.final_train_loss)
    sidecar = json.loads(export_pretrained(tmp_path / "run", "m", tmp_path / "m").read_text())
    assert sidecar["training"][option] == value and sidecar["training"]["kl_warmup_images"] == 8


def test_coordinate_channels_are_for_the_image_vae_and_reach_the_bundled_model(dataset, tmp_path):
    with pytest.raises(ValueError, match="coordinate_channels is a layout of the image VAE"):
        TrainingConfig(model="range", coordinate_channels=True)
    config = dataclasses.replace(TINY_IMAGE, coordinate_channels=True)
    train_vae(config, dataset, tmp_path / "run")
    export_pretrained(tmp_path / "run", "m", tmp_path / "m")
    model = pretrained.load("m", folder=tmp_path / "m")
    assert model.coordinate_channels and model.config()["coordinate_channels"] is True
    resumed = train_vae(
        dataclasses.replace(config, max_images=6), dataset, tmp_path / "run", resume=True
    )
    assert resumed.images_seen == 6


def test_the_kl_weight_ramps_up_over_the_warmup_then_stays_at_beta():
    from lidar_nav_envs.vae_training.config import kl_weight

    config = TrainingConfig(beta=2.0, kl_warmup_images=100)
    assert [kl_weight(config, n) for n in (0, 25, 100, 1000)] == [0.0, 0.5, 2.0, 2.0]
    assert kl_weight(TrainingConfig(beta=2.0), 0) == 2.0
    with pytest.raises(ValueError, match="kl_warmup_images"):
        TrainingConfig(kl_warmup_images=-1)


def test_a_snapshot_exports_with_its_own_images_and_validation_losses(dataset, tmp_path):
    from lidar_nav_envs.vae_training import snapshot_model
    from lidar_nav_envs.vae_training.loop import validation_losses

    config = dataclasses.replace(RANGE, epochs=1, max_images=16, snapshot_every_images=8)
    train_vae(config, dataset, tmp_path / "run")
    sidecar = json.loads(
        export_pretrained(tmp_path / "run", "m8", tmp_path / "m", snapshot=8).read_text()
    )
    train_scans = len(load_split(dataset, "train"))
    assert sidecar["training"]["images_seen"] == 8 and 0 < train_scans == split_size(dataset)
    assert sidecar["training"]["epochs_completed"] == 8 // train_scans
    assert sidecar["losses"]["final_train"] is None
    loss, reconstruction, kl = validation_losses(
        snapshot_model(tmp_path / "run", 8), config, dataset
    )
    assert sidecar["losses"]["final_validation"] == pytest.approx(loss)
    assert loss == pytest.approx(reconstruction + kl) and np.isfinite(loss)
    exported = pretrained.load("m8", folder=tmp_path / "m").state_dict()
    for key, value in snapshot_model(tmp_path / "run", 8).state_dict().items():
        expected = value.half().float() if value.is_floating_point() else value  # float16
        torch.testing.assert_close(exported[key], expected)
    with pytest.raises(RunError, match="no snapshot after 9 images"):
        export_pretrained(tmp_path / "run", "m9", tmp_path / "m", snapshot=9)
    record_path = tmp_path / "run" / "config.json"
    record = json.loads(record_path.read_text())
    record["dataset"]["folder"] = str(tmp_path / "moved")
    record_path.write_text(json.dumps(record))
    with pytest.raises(RunError, match=r"the run's dataset, which is gone from .*moved"):
        export_pretrained(tmp_path / "run", "m8", tmp_path / "again", snapshot=8)


def test_decoder_only_trains_the_decoder_and_keeps_the_encoder_and_its_latent(dataset, tmp_path):
    with pytest.raises(ValueError, match="decoder_only keeps the encoder as it is; it needs"):
        TrainingConfig(decoder_only=True)
    first = tmp_path / "first"
    train_vae(dataclasses.replace(RANGE, epochs=1), dataset, first)
    source, _, _ = trained_model(first)
    config = dataclasses.replace(RANGE, epochs=1, init_from=str(first), decoder_only=True)
    train_vae(config, dataset, tmp_path / "second")
    tuned, _, _ = trained_model(tmp_path / "second")
    before, after = source.state_dict(), tuned.state_dict()
    encoder = [key for key in before if key.startswith("encoder.")]
    assert any("running_mean" in key for key in encoder)  # batch-norm statistics kept too
    for key in encoder:
        assert torch.equal(before[key], after[key]), key
    assert any(not torch.equal(before[k], after[k]) for k in before if k.startswith("decoder."))
    scans = torch.as_tensor(load_split(dataset, "test").ranges[:4])
    source.eval(), tuned.eval()
    with torch.no_grad():
        assert torch.equal(source.encode(scans)[0], tuned.encode(scans)[0])
    sidecar = json.loads(export_pretrained(tmp_path / "second", "m", tmp_path / "m").read_text())
    assert sidecar["training"]["decoder_only"] is True
