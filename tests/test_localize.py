import json

import numpy as np
import pytest

from text2pos import cli
from text2pos.errors import InputError
from text2pos.localize import MAX_CHARACTERS, Localizer, parse_description


@pytest.fixture(scope="module")
def localizer(tiny_data, tiny_models):
    coarse, fine = tiny_models
    return Localizer.load(tiny_data, coarse, fine)


def a_description(localizer, d=0):
    return " ".join(str(h) for h in localizer.database.desc_hints[d])


def test_parse_description_splits_hints():
    hints = parse_description(
        "The pose is west of a  dark-green vegetation. the pose is north of a gray pole"
    )
    assert hints == [
        "The pose is west of a dark-green vegetation.",
        "the pose is north of a gray pole.",
    ]


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "empty"),
        ("   . . ", "empty"),
        ("The pose is west of a gray unicorn.", "names no object class"),
        ("x" * (MAX_CHARACTERS + 1), "characters"),
        ("The pose is west of a pole. " * 40, "sentences"),
        (42, "expected text"),
    ],
)
def test_bad_descriptions_are_refused(text, message):
    with pytest.raises(InputError, match=message):
        parse_description(text)


def test_unknown_words_are_refused(localizer):
    with pytest.raises(InputError, match="unknown word.*'purple'"):
        localizer.localize("The pose is west of a purple pole.")


@pytest.mark.parametrize("k", [0, -1, 10_000, 2.5, "3", True])
def test_k_out_of_range_is_refused(localizer, k):
    with pytest.raises(InputError, match="k:"):
        localizer.localize(a_description(localizer), k=k)


def test_localize_ranks_cells_of_the_map(localizer):
    answers = localizer.localize(a_description(localizer), k=5)
    assert [a.rank for a in answers] == [1, 2, 3, 4, 5]
    scores = [a.score for a in answers]
    assert scores == sorted(scores, reverse=True)
    db = localizer.database
    for a in answers:
        c = a.cell_index
        assert str(localizer.cell_ids[c]) == a.cell_id
        assert db.scenes[db.cell_scene[c]] == a.scene
        # the fine estimate lies in (or at the edge of) its cell
        assert np.all(np.abs(np.array(a.xy) - db.cell_center_w[c]) <= db.cell_size[c] / 2 + 1)
    # faiss ranks as scoring every cell by hand
    hints = [parse_description(a_description(localizer))]
    brute = localizer.cell_embeddings @ localizer.embed_descriptions(hints)[0]
    assert [a.cell_index for a in answers] == np.argsort(-brute)[:5].tolist()
    np.testing.assert_allclose(scores, np.sort(brute)[::-1][:5], rtol=1e-5)


def test_added_index_rows_answer_in_their_cell(tiny_data, tiny_models):
    coarse, fine = tiny_models
    localizer = Localizer.load(tiny_data, coarse, fine, split="val")
    hints = [parse_description(a_description(localizer))]
    query = localizer.embed_descriptions(hints)
    before, _ = localizer.retrieve(hints, 3)
    target = int(before[0, -1])  # ranked third so far
    localizer.add_index_rows(query, np.array([target]))  # a row equal to the query itself
    cells, scores = localizer.retrieve(hints, 3)
    assert cells[0, 0] == target
    np.testing.assert_allclose(scores[0, 0], 1.0, rtol=1e-5)
    assert cells[0, 1:].tolist() == before[0, :2].tolist()
    assert localizer.localize(a_description(localizer), k=1)[0].cell_index == target
    with pytest.raises(ValueError, match="cells must lie"):
        localizer.add_index_rows(query, np.array([localizer.num_cells]))
    with pytest.raises(ValueError, match="embeddings"):
        localizer.add_index_rows(query[:, :3], np.array([0]))


def test_cached_hint_states_give_the_text_encoders_outputs(localizer):
    import torch

    from text2pos.inputs.text import TextInputs
    from text2pos.localize import HintStates

    hints = [parse_description(a_description(localizer, d)) for d in range(4)]
    for model, inputs in (
        (localizer.coarse, localizer.coarse_text),
        (localizer.fine, localizer.fine_text),
    ):
        assert isinstance(inputs, HintStates)
        tokens = TextInputs("lstm", inputs.vocabulary)(hints)
        with torch.no_grad():
            full = model.text(tokens)
            first = model.text(inputs(hints))
            again = model.text(inputs(hints[::-1]))
        assert set(full) == {"description", "hints"}
        for key, a in full.items():
            b, c = first[key], again[key]
            torch.testing.assert_close(b, a, rtol=1e-4, atol=1e-5)
            torch.testing.assert_close(c, a.flip(0), rtol=1e-4, atol=1e-5)
    small = HintStates(localizer.coarse.text, localizer.vocabulary, "cpu", capacity=3)
    states = small(hints[:1])["hint_states"]
    assert states.shape[:2] == (1, len(hints[0])) and len(small.states) == 3
    assert list(small.states) == hints[0][-3:]  # the least recently used went first


def test_cell_index_is_cached_and_rebuilt(tiny_data, tiny_models, tmp_path):
    import shutil

    coarse, fine = tiny_models
    run = tmp_path / "run"
    run.mkdir()
    for f in coarse.parent.glob("*.pt"):
        shutil.copy(f, run / f.name)
    first = Localizer.load(tiny_data, run / "coarse.pt", run / "fine.pt", split="val")
    (index,) = (run / "cell_index").glob("*.npz")
    stamp = index.stat().st_mtime_ns
    again = Localizer.load(tiny_data, run / "coarse.pt", run / "fine.pt", split="val")
    assert index.stat().st_mtime_ns == stamp
    np.testing.assert_array_equal(first.cell_embeddings, again.cell_embeddings)
    # another coarse model in the same place: the index follows it
    import torch

    payload = torch.load(run / "coarse.pt", weights_only=True)
    payload["state_dict"] = {k: v * 0.5 + 0.01 for k, v in payload["state_dict"].items()}
    torch.save(payload, run / "coarse.pt")
    changed = Localizer.load(tiny_data, run / "coarse.pt", run / "fine.pt", split="val")
    assert index.stat().st_mtime_ns != stamp
    assert not np.allclose(changed.cell_embeddings, first.cell_embeddings)


def test_wrong_checkpoint_is_refused(tiny_data, tiny_models):
    coarse, fine = tiny_models
    with pytest.raises(InputError, match="a fine checkpoint, expected coarse"):
        Localizer.load(tiny_data, fine, fine)
    with pytest.raises(InputError, match="no split"):
        Localizer.load(tiny_data, coarse, fine, split="nope")


def test_localize_cli(tiny_data, tiny_models, localizer, capsys):
    coarse, fine = tiny_models
    text = a_description(localizer, 3)
    args = ["localize", "--data", str(tiny_data), "--coarse", str(coarse), "--fine", str(fine)]
    assert cli.main(args + ["--k", "3", "--json", text]) == 0
    answers = json.loads(capsys.readouterr().out)
    assert len(answers) == 3 and {"x", "y", "cell_id", "score", "scene"} <= set(answers[0])
    assert cli.main(args + ["--k", "0", text]) == 2
    assert "k:" in capsys.readouterr().err
    assert cli.main(args + [""]) == 2
    assert "empty" in capsys.readouterr().err
