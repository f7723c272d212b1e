import pytest
import torch

from text2pos import config
from text2pos.cli import build_parser
from text2pos.config import ConfigError
from text2pos.models.checkpoint import FORMAT_VERSION, load_checkpoint, load_model


def test_replace_merges_nested_configs():
    best = config.COARSE_PRESETS["best"]
    conf = config.replace(best, model={"dim": 64})
    assert conf.model.dim == 64
    # the preset's other model fields stay, not the class defaults
    assert conf.model.loss == "infonce" and conf.model.temperature_floor == 0.05
    assert conf.model.initial_temperature == best.model.initial_temperature


def test_parse_overrides_dotted_keys_and_values():
    overrides = config.parse_overrides(
        ["model.dim=64", "model.text_encoder=sentence", "epochs=3", 'model={"layers": 3}']
    )
    assert overrides == {"model": {"dim": 64, "text_encoder": "sentence", "layers": 3}, "epochs": 3}
    conf = config.replace(config.COARSE_PRESETS["best"], **overrides)
    assert (conf.model.dim, conf.model.layers, conf.epochs) == (64, 3, 3)
    assert conf.model.text_encoder == "sentence" and conf.model.loss == "infonce"


@pytest.mark.parametrize(
    "items, message",
    [
        (["dim"], "expected KEY=VALUE"),
        (["=3"], "expected KEY=VALUE"),
        (["model=3", "model.dim=4"], "set to a value and to fields"),
    ],
)
def test_parse_overrides_errors(items, message):
    with pytest.raises(ConfigError, match=message):
        config.parse_overrides(items)


def test_unknown_nested_key_is_rejected():
    with pytest.raises(ConfigError, match="unknown key"):
        config.replace(config.COARSE_PRESETS["best"], **config.parse_overrides(["model.dimm=3"]))


def test_cli_set_keeps_the_preset(monkeypatch, tmp_path):
    """``train coarse --preset best --set model.dim=64`` trains best's model at width 64."""
    from text2pos import cli
    from text2pos.training import coarse

    seen = {}
    monkeypatch.setattr(coarse, "main", lambda conf, *a: seen.setdefault("conf", conf))
    args = build_parser().parse_args(
        ["train", "coarse", "--data", "D", "--out", str(tmp_path), "--pointnet", "P"]
        + ["--preset", "best", "--set", "model.dim=64", "--epochs", "2"]
    )
    cli._train(args)
    conf = seen["conf"]
    assert conf.model.dim == 64 and conf.epochs == 2
    assert conf.model.loss == "infonce" and conf.model.initial_temperature == 0.2


def test_version_1_checkpoints_load(tmp_path):
    """A checkpoint of format version 1 (loss and temperatures in the training config)
    loads into the current model config."""
    from text2pos.models.coarse import CoarseModel

    best = config.COARSE_PRESETS["best"]
    model = CoarseModel(best.model, 10, 8)
    v1_config = config.to_dict(best)
    model_fields = v1_config["model"]
    for old, new in [
        ("loss", "loss"),
        ("margin", "margin"),
        ("initial_temperature", "initial_temperature"),
        ("temperature", "temperature_floor"),
    ]:
        v1_config[old] = model_fields.pop(new)
    payload = {
        "format_version": 1,
        "kind": "coarse",
        "state_dict": model.state_dict(),
        "config": v1_config,
        "extra": {"vocabulary": ["w"] * 10, "feature_dim": 8},
        "metrics": {},
    }
    torch.save(payload, tmp_path / "coarse.pt")
    upgraded = load_checkpoint(tmp_path / "coarse.pt", "coarse")
    assert upgraded["format_version"] == FORMAT_VERSION
    loaded, conf, _ = load_model(tmp_path / "coarse.pt", "coarse")
    assert conf == best
    assert loaded.temperature().item() == pytest.approx(model.temperature().item())


@pytest.mark.parametrize("text_encoder, unused", [("lstm", "hint_lstm"), ("sentence", "out")])
def test_version_2_fine_checkpoints_load(tmp_path, text_encoder, unused):
    """A fine checkpoint of format version 2, whose text encoder made a description it
    never used, loads without those weights and gives the same hint embeddings."""
    from text2pos.models.fine import FineModel
    from text2pos.models.text import LSTMTextEncoder, SentenceHintEncoder

    conf = config.replace(config.FINE_PRESETS["best"], model={"text_encoder": text_encoder})
    model = FineModel(conf.model, 10, 8).eval()
    if text_encoder == "lstm":
        old_text = LSTMTextEncoder(10, conf.model.dim)
    else:
        old_text = SentenceHintEncoder(conf.model.sentence_dim, conf.model.dim)
    old_weights = {f"text.{k}": v for k, v in old_text.state_dict().items() if k.startswith(unused)}
    assert old_weights and not set(old_weights) & set(model.state_dict())
    payload = {
        "format_version": 2,
        "kind": "fine",
        "state_dict": {**model.state_dict(), **old_weights},
        "config": config.to_dict(conf),
        "extra": {"vocabulary": ["w"] * 10, "feature_dim": 8},
        "metrics": {},
    }
    torch.save(payload, tmp_path / "fine.pt")
    assert load_checkpoint(tmp_path / "fine.pt", "fine")["format_version"] == FORMAT_VERSION
    loaded, _, _ = load_model(tmp_path / "fine.pt", "fine")
    if text_encoder == "lstm":
        batch = {"tokens": torch.randint(1, 10, (2, 3, 5))}
    else:
        batch = {"hint_embeddings": torch.randn(2, 3, conf.model.sentence_dim)}
    with torch.no_grad():
        assert torch.equal(loaded.text(batch)["hints"], model.text(batch)["hints"])


def test_learning_rate_schedule_warms_up_and_decays_to_zero() -> None:
    from text2pos.config import CoarseConfig
    from text2pos.training.loop import learning_rate_schedule

    def factors(conf: CoarseConfig, steps_per_epoch: int) -> list[float]:
        optimizer = torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=1.0)
        schedule = learning_rate_schedule(optimizer, conf, steps_per_epoch)
        out = []
        for _ in range(conf.epochs * steps_per_epoch):
            out.append(optimizer.param_groups[0]["lr"])
            optimizer.step()
            schedule.step()
        return out

    assert factors(CoarseConfig(epochs=2), 5) == [1.0] * 10
    lr = factors(CoarseConfig(epochs=4, schedule="cosine", warmup_epochs=1), 10)
    assert lr[:10] == pytest.approx([(i + 1) / 10 for i in range(10)])
    assert all(a >= b for a, b in zip(lr[9:], lr[10:]))  # never rises after the warm-up
    assert lr[-1] < 0.01
    with pytest.raises(ConfigError, match="schedule"):
        CoarseConfig(schedule="step")
    with pytest.raises(ConfigError, match="warmup_epochs"):
        CoarseConfig(epochs=2, warmup_epochs=3)
    from text2pos.config import FineConfig

    assert factors(FineConfig(epochs=3, schedule="cosine"), 4)[-1] < 0.1
    with pytest.raises(ConfigError, match="schedule"):
        FineConfig(schedule="step")


@pytest.mark.parametrize(
    "model, message",
    [
        ({"relative_positions": True}, "only the transformer cell encoder"),
        ({"hint_aggregation": "gru"}, "is not joined, lstm or transformer"),
        ({"text_encoder": "sentence", "hint_aggregation": "transformer"}, "only the lstm text"),
        ({"published_layers": True, "cell_encoder": "transformer"}, "EdgeConv without size"),
    ],
)
def test_coarse_model_options_that_do_not_fit_are_refused(model, message):
    with pytest.raises(ConfigError, match=message):
        config.replace(config.COARSE_PRESETS["best"], model=model)


@pytest.mark.parametrize(
    "model", [{"kind": "regressor"}, {"text_encoder": "sentence"}, {"size_embedding": True}]
)
def test_published_fine_layers_need_the_matcher_and_the_lstm(model):
    with pytest.raises(ConfigError, match="published_layers"):
        config.replace(config.FINE_PRESETS["paper"], model={**model, "published_layers": True})


def test_free_omit_color_is_a_share():
    with pytest.raises(ConfigError, match="free_omit_color"):
        config.EvaluateConfig(free_omit_color=1.5)
