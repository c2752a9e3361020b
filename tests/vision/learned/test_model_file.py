"""Model files: the weights of each stage round-trip exactly, and a file whose bytes are not what its sha256
says, or that is not a model at all, is refused by name."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from server.vision.learned import nets, predict
from server.vision.learned.config import DecodeConfig, NetConfig, Role
from server.vision.learned.model_file import ModelFile, ModelFileError, sha256_of
from tests.vision.learned.synthetic import sample


def _random_model(role: Role) -> ModelFile:
    net = NetConfig.default(role)
    torch.manual_seed(1)
    states = [nets.build(net, s).state_dict() for s in range(1, nets.stages(net) + 1)]
    return ModelFile(net, states, {"run": 7})


@pytest.mark.parametrize("role", list(Role))
def test_a_model_file_round_trips_its_weights_and_predictions(tmp_path: Path, role: Role) -> None:
    model = _random_model(role)
    sha = model.save(tmp_path / "m.pt")
    assert sha == sha256_of(tmp_path / "m.pt")
    back = ModelFile.load(tmp_path / "m.pt", sha256=sha)
    assert back.net == model.net and back.meta == {"run": 7}
    for a, b in zip(model.states, back.states, strict=True):
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    gray = sample(1, 1032, 772).gray
    x, y = model.networks(), back.networks()
    if role is Role.PULLPOINTS:
        box = [(400.0, 300.0, 480.0, 380.0)]
        assert predict.pull_points(x, model.net, gray, box) == predict.pull_points(y, back.net, gray, box)
    else:
        dec = DecodeConfig(endpoint_threshold=0.0, knot_threshold=0.0)
        fn = predict.endpoints if role is Role.ENDPOINTS else predict.knots
        assert fn(x[0], model.net, gray, dec) == fn(y[0], back.net, gray, dec)


def test_a_corrupt_or_foreign_file_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "m.pt"
    sha = _random_model(Role.ENDPOINTS).save(path)
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(ModelFileError, match=f"does not match the expected {sha}"):
        ModelFile.load(path, sha256=sha)
    path.write_bytes(bytes(data[: len(data) // 3]))
    with pytest.raises(ModelFileError, match="not a readable torch file"):
        ModelFile.load(path)
    torch.save({"weights": np.zeros(3).tolist()}, path)
    with pytest.raises(ModelFileError, match="not an sgtm-model/1 file"):
        ModelFile.load(path)
    with pytest.raises(ModelFileError, match="no such file"):
        ModelFile.load(tmp_path / "missing.pt")


def test_a_model_decodes_at_its_own_operating_threshold_for_its_role_only() -> None:
    base = DecodeConfig()
    knots = ModelFile(NetConfig.default(Role.KNOTS), [], {"threshold": 0.55})
    assert knots.decode(base).knot_threshold == 0.55
    assert knots.decode(base).endpoint_threshold == base.endpoint_threshold
    ends = ModelFile(NetConfig.default(Role.ENDPOINTS), [], {"threshold": 0.4})
    assert ends.decode(base).endpoint_threshold == 0.4 and ends.decode(base).knot_threshold == base.knot_threshold
    assert ModelFile(NetConfig.default(Role.ENDPOINTS), [], {}).decode(base) == base  # older files: the default
