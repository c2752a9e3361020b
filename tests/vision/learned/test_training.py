"""Training the learned perception networks for real (tiny versions, on synthetic frames): the loss falls, a
checkpoint resumes at its step with the batches it would have seen, and bad data is refused by name."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
import torch

from server.vision.learned.config import Arch, NetConfig, Role, TrainConfig
from server.vision.learned.data import DatasetError
from server.vision.learned.evaluation import THRESHOLD_GRID
from server.vision.learned.model_file import CHECKPOINT_FORMAT, ModelFile, load_checkpoint
from server.vision.learned.training import CHECKPOINT, Trainer
from tests.vision.learned.synthetic import samples


def tiny(role: Role) -> NetConfig:
    """The role's compact network, narrow and at full synthetic resolution."""
    return replace(NetConfig.default(role), input_scale=1.0, width=16, crop_px=48)


def cfg(**kw) -> TrainConfig:
    return TrainConfig(**{"epochs": 4, "batch_size": 4, "seed": 0, "threads": 1, **kw})


@pytest.mark.parametrize("role", list(Role))
def test_a_tiny_network_trains_and_its_loss_falls(tmp_path: Path, role: Role) -> None:
    result = Trainer(tiny(role), cfg(lr_schedule="constant"), samples(16), tmp_path).run()
    losses = [h["loss"] for h in result.history]
    assert result.status == "finished" and result.epochs_done == 4 and result.step == result.total_steps
    assert losses[-1] < 0.7 * losses[0], losses
    assert result.metrics is not None and result.n_val >= 1
    model = ModelFile.load(result.model_path, sha256=result.sha256)
    assert model.net == tiny(role) and model.meta["dataset_hash"] == result.dataset_hash
    assert model.meta["seed"] == 0 and model.meta["metrics"] == result.metrics
    if role is Role.PULLPOINTS:
        assert model.meta["threshold"] is None
    else:  # chosen on the validation images, and the metrics are the ones there
        assert model.meta["threshold"] in THRESHOLD_GRID and result.metrics["threshold"] == model.meta["threshold"]


def test_the_learning_rate_falls_along_a_half_cosine_to_its_floor() -> None:
    c = TrainConfig(lr=1e-3, lr_floor=0.1)
    assert c.lr_at(0, 11) == pytest.approx(1e-3)
    assert c.lr_at(5, 11) == pytest.approx(1e-3 * (0.1 + 0.9 * 0.5))
    assert c.lr_at(10, 11) == pytest.approx(1e-4)
    assert TrainConfig(lr_schedule="constant").lr_at(7, 11) == TrainConfig().lr
    with pytest.raises(ValueError, match="schedule"):
        TrainConfig(lr_schedule="step")


def test_training_stopped_midway_resumes_at_its_step_and_ends_where_an_unbroken_run_does(tmp_path: Path) -> None:
    net, data = tiny(Role.ENDPOINTS), samples(12)
    whole = Trainer(net, cfg(epochs=2), data, tmp_path / "whole").run()

    steps = []
    stopped = Trainer(net, cfg(epochs=2), data, tmp_path / "broken").run(
        on_progress=lambda p: steps.append(p.step), should_stop=lambda: bool(steps) and steps[-1] >= 4
    )
    assert stopped.status == "cancelled" and stopped.step == 4  # 3 steps an epoch (10 training images)
    ck = load_checkpoint(tmp_path / "broken" / CHECKPOINT)
    assert ck["format"] == CHECKPOINT_FORMAT and ck["step"] == 4 and (ck["epoch"], ck["position"]) == (1, 4)

    resumed = Trainer(net, cfg(epochs=2), data, tmp_path / "broken").run()
    assert resumed.resumed_from_step == 4 and resumed.status == "finished"
    assert resumed.step == whole.step == whole.total_steps
    assert [h["epoch"] for h in resumed.history] == [1, 2]
    a = ModelFile.load(whole.model_path).states[0]
    b = ModelFile.load(resumed.model_path).states[0]
    for k in a:
        assert torch.allclose(a[k].float(), b[k].float(), atol=1e-4), k


def test_a_checkpoint_of_other_data_is_not_resumed(tmp_path: Path) -> None:
    Trainer(tiny(Role.KNOTS), cfg(epochs=1), samples(8), tmp_path).run()
    with pytest.raises(DatasetError, match="another version of the data"):
        Trainer(tiny(Role.KNOTS), cfg(epochs=1), samples(10), tmp_path).run()


def test_nothing_to_learn_is_refused_by_name(tmp_path: Path) -> None:
    no_knots = [s for s in samples(8) if not s.annotation.knots]
    with pytest.raises(DatasetError, match="no images with labelled pull points"):
        Trainer(tiny(Role.PULLPOINTS), cfg(), no_knots, tmp_path)
    with pytest.raises(DatasetError, match="no labelled images"):
        Trainer(tiny(Role.ENDPOINTS), cfg(), [], tmp_path)
    with pytest.raises(ValueError, match="cannot detect knots"):
        NetConfig(Role.KNOTS, Arch.FCN_RESNET50)


def test_a_checkpoint_with_other_settings_is_not_resumed_and_epochs_end_without_validation(tmp_path: Path) -> None:
    ends = []
    result = Trainer(tiny(Role.ENDPOINTS), cfg(epochs=2, val_fraction=0.0), samples(6), tmp_path).run(
        on_progress=lambda p: p.epoch_end and ends.append((p.epoch, p.val))
    )
    assert ends == [(1, None), (2, None)] and result.n_val == 0 and result.model_path is not None
    with pytest.raises(DatasetError, match=r"other settings: .*val_fraction 0.0 \(now 0.2\)"):
        Trainer(tiny(Role.ENDPOINTS), cfg(epochs=3), samples(6), tmp_path).run()
    more = Trainer(tiny(Role.ENDPOINTS), cfg(epochs=3, val_fraction=0.0, threads=2), samples(6), tmp_path).run()
    assert more.resumed_from_step == result.step and more.epochs_done == 3  # more epochs and threads are fine


def test_a_models_own_suggestions_are_not_trained_on(tmp_path: Path) -> None:
    import json

    import cv2

    from server.vision.label_formats import LabelledImage, to_coco
    from server.vision.learned.data import load_coco

    images = []
    for s in samples(3):
        cv2.imwrite(str(tmp_path / f"{s.image_id}.png"), s.gray)
        images.append(LabelledImage(s.image_id, 160, 120, suggestion=s.annotation.to_doc()))
    coco = to_coco("set", images, suggestions=True)
    for i, img in enumerate(coco["images"]):
        img["sgtm"]["suggestion_source"] = "model" if i < 2 else "sim"
    (tmp_path / "coco.json").write_text(json.dumps(coco))
    assert [s.image_id for s in load_coco(tmp_path / "coco.json")] == [2]
