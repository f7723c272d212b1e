import pytest
import torch

from text2pos import config
from text2pos.training import coarse, fine


@pytest.mark.parametrize("stage", ["coarse", "fine"])
def test_training_is_deterministic(stage, tiny_data, tiny_pointnet, tmp_path):
    # The same config, seed and thread count give the same checkpoint, run after run.
    module = {"coarse": coarse, "fine": fine}[stage]
    presets = {"coarse": config.COARSE_PRESETS, "fine": config.FINE_PRESETS}[stage]
    conf = config.replace(presets["best"], epochs=1)
    runs = [module.main(conf, tiny_data, tiny_pointnet, tmp_path / name) for name in "ab"]
    first, second = (torch.load(path, weights_only=True)["state_dict"] for path in runs)
    assert first.keys() == second.keys()
    differ = [name for name in first if not torch.equal(first[name], second[name])]
    assert not differ
