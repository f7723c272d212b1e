"""Typed configs with named presets.

Every stage takes one dataclass config. ``from_dict`` rejects unknown keys so that a typo
fails at once, and ``to_dict`` gives the resolved config that is saved next to every output.
"""

from __future__ import annotations

import dataclasses
import json
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from text2pos.errors import InputError
from text2pos.io import write_json

# Above this many cells the coarse search is approximate (``localize.cell_search_index``).
APPROXIMATE_ABOVE = 50_000

T = TypeVar("T")


class ConfigError(InputError):
    """A config with an unknown key, a wrong type or an invalid value."""


def to_dict(conf: Any) -> dict[str, Any]:
    """The config as plain JSON values (tuples become lists), as it is saved."""
    return json.loads(json.dumps(dataclasses.asdict(conf)))


def from_dict(cls: type[T], values: dict[str, Any]) -> T:
    """Build ``cls`` from a (possibly partial) dict, rejecting unknown keys."""
    if not isinstance(values, dict):
        raise ConfigError(f"{cls.__name__}: expected a mapping, got {type(values).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ConfigError(
            f"{cls.__name__}: unknown key(s) {', '.join(unknown)}; known: {', '.join(fields)}"
        )
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for name, value in values.items():
        kind = hints[name]
        if dataclasses.is_dataclass(kind):
            value = from_dict(kind, value)
        elif kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        elif kind in (int, float, str, bool) and not isinstance(value, kind):
            raise ConfigError(f"{cls.__name__}.{name}: expected {kind.__name__}, got {value!r}")
        elif typing.get_origin(kind) is tuple:
            value = tuple(value)
        kwargs[name] = value
    return cls(**kwargs)


def _deep_merge(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    merged = dict(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            value = _deep_merge(merged[key], value)
        merged[key] = value
    return merged


def replace(conf: T, **overrides: Any) -> T:
    """A copy of ``conf`` with overrides, checked like ``from_dict``. Nested configs are
    merged, not replaced: ``replace(conf, model={"dim": 64})`` keeps the other fields of
    ``conf.model``."""
    return from_dict(type(conf), _deep_merge(to_dict(conf), overrides))


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """``--set`` arguments ``KEY=VALUE`` as a nested dict for ``replace``. A dotted key
    reaches into nested configs (``model.dim=64``); the value is JSON, or else a plain
    string (``device=cuda``)."""
    overrides: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text
        *parents, leaf = key.split(".")
        node = overrides
        for part in parents:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise ConfigError(f"--set {item!r}: {part} is set to a value and to fields")
            node = child
        if isinstance(value, dict) and isinstance(node.get(leaf), dict):
            value = _deep_merge(node[leaf], value)
        node[leaf] = value
    return overrides


def save(conf: Any, path: Path) -> None:
    write_json(path, to_dict(conf))


@dataclass(frozen=True)
class SynthConfig:
    """The procedural city. Lengths in metres."""

    num_train: int = 1  # districts per split
    num_val: int = 1
    num_test: int = 1
    # Driven trajectory length per district. The small city's training district is twice
    # as long as its others: data is what the demo's models lack most (measured with the
    # demo's schedule on 2026-12-15: twice the training data doubled the test recall).
    train_length_m: float = 1400.0
    val_length_m: float = 600.0
    test_length_m: float = 600.0
    block_min_m: float = 45.0  # street spacing of the jittered grid
    block_max_m: float = 120.0
    curvature_m: float = 14.0  # max sideways bulge of a curved street
    curved_share: float = 0.4  # share of streets that are curved
    scan_range_m: float = 50.0  # the scanner sees this far from the trajectory
    density_near: float = 10.0  # points per m^2 on a surface next to the vehicle
    density_falloff_m: float = 15.0  # density halves at this distance
    # Look-alike places: streets draw their furniture and facades from a few shared styles.
    num_styles: int = 4
    window_frames: int = 250  # frames per static window; neighbours overlap
    window_overlap_frames: int = 25
    # What makes a real scan harder than the city above (docs/dataset.md, "A city as hard
    # as KITTI-360"). Each is off at 0 / False, draws from a random stream of its own and
    # changes only what it names.
    # KITTI-360 annotates each house of a row as its own building instance, and most of
    # Karlsruhe's streets are rows of attached houses: lots become houses this wide (mean).
    house_width_m: float = 0.0
    # Front gardens, verges and open lots hold bushes and shrubs, which the stuff
    # clustering keeps as separate vegetation objects (Text2Pos, Sec. 3): per lot, mean.
    bushes_per_lot: float = 0.0
    # Streets are built of the same few materials: every road one asphalt, every sidewalk
    # one paving, every tree one foliage; objects of a class then differ by how they are lit.
    shared_materials: bool = False
    # The points' colours come from camera images taken in sun or shade on the day of the
    # drive: each object's colour is scaled by exp(N(0, lighting_sigma)).
    lighting_sigma: float = 0.0
    # Share of the kerb's parking places taken by a car. KITTI360Pose leaves out vehicles,
    # so what a car hid from the scanner (the ground under it, the low part of the
    # sidewalk behind it) is a hole in the map.
    parked_car_share: float = 0.0
    # KITTI-360 labels its accumulated scans with rough bounding primitives drawn around
    # each object (Liao et al., KITTI-360, 2022): the ground, grass and leaves inside a
    # pole's, sign's or bin's box, grown by this margin, take that object's label.
    label_box_margin_m: float = 0.0
    # A mobile scanner records only what is in its line of sight from the street (Liao et
    # al., KITTI-360, 2022: the static point clouds accumulate the vehicle's laser scans):
    # the back and far sides of buildings, and what stands behind buildings, garages and
    # walls, are not in the map.
    line_of_sight: bool = False
    # Mean crown width of street and garden trees (0: 4-6.4 m, young trees). Karlsruhe's
    # streets are lined with mature trees whose crowns, 8-12 m wide, touch their
    # neighbours'; the per-cell clustering joins touching crowns into one vegetation object
    # larger than a cell (Text2Pos, Sec. 3: keeping an object with 250 points in a cell "is
    # important for stuff classes, such as tree or building").
    street_tree_crown_m: float = 0.0
    # The points' colours come from camera images taken on a sunny day: buildings and trees
    # cast shadows over the street, the facades and each other. A shaded surface gets only
    # the sky's light, about a fifth of the sun's, which a camera's gamma of 2.2 records
    # as about half the brightness: the colour of a point in shadow is scaled by this
    # (0: no shadows).
    shadow_brightness: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.house_width_m < 0 or self.bushes_per_lot < 0 or self.lighting_sigma < 0:
            raise ConfigError("house_width_m, bushes_per_lot and lighting_sigma must be >= 0")
        if 0 < self.house_width_m < 4:
            raise ConfigError("house_width_m: houses are at least 4 m wide (0: off)")
        if not 0.0 <= self.parked_car_share <= 1.0:
            raise ConfigError(f"parked_car_share: {self.parked_car_share} is not in [0, 1]")
        if self.street_tree_crown_m != 0 and not 4.0 <= self.street_tree_crown_m <= 20.0:
            raise ConfigError(
                f"street_tree_crown_m: {self.street_tree_crown_m} is not in [4, 20] (0: off)"
            )
        if not 0.0 <= self.shadow_brightness < 1.0:
            raise ConfigError(f"shadow_brightness: {self.shadow_brightness} is not in [0, 1)")
        if not 0.0 <= self.label_box_margin_m <= 2.0:
            raise ConfigError(f"label_box_margin_m: {self.label_box_margin_m} is not in [0, 2]")


# The realism options of the `kitti360` presets (docs/dataset.md, "A city as hard as
# KITTI-360"): all but label_box_margin_m (measured without a model only, where it barely
# moved the statistics) and shadow_brightness (it made retrieval easier, the opposite of
# what KITTI-360 shows).
REALISM = {
    "house_width_m": 8.0,
    "bushes_per_lot": 1.0,
    "shared_materials": True,
    "lighting_sigma": 0.2,
    "parked_car_share": 0.5,
    "line_of_sight": True,
    "street_tree_crown_m": 10.0,
}
FULL_SIZE = {
    "num_train": 5,
    "num_val": 1,
    "num_test": 3,
    "train_length_m": 5200.0,
    "val_length_m": 3000.0,
    "test_length_m": 3400.0,
}
SYNTH_PRESETS: dict[str, SynthConfig] = {
    "small": SynthConfig(),
    "full": SynthConfig(**FULL_SIZE),
    "kitti360": SynthConfig(**FULL_SIZE, **REALISM),
    "kitti360-small": SynthConfig(**REALISM),
}


@dataclass(frozen=True)
class PrepareConfig:
    """Building the KITTI360Pose-style dataset from a KITTI-360 layout."""

    cell_size_m: float = 30.0
    cell_stride_m: float = 10.0
    cell_max_dist_m: float = 30.0  # cell centres within this of the trajectory
    cell_min_objects: int = 6
    cell_min_share: float = 1 / 3  # an instance is in a cell with this share of its points...
    cell_min_points: int = 250  # ...or this many points inside
    dbscan_eps_m: float = 0.75
    dbscan_min_samples: int = 5
    cluster_min_points: int = 250
    location_spacing_m: float = 10.0  # trajectory locations for queries
    positions_per_location: int = 4
    position_max_shift_m: float = 15.0  # up to half a cell from the location
    num_hints: int = 6
    hint_radius_m: float = 15.0
    on_top_radius_m: float = 1.5
    # A hinted object matches a ground-truth-cell object holding this share of its points.
    match_min_share: float = 0.5
    strategies: tuple[str, ...] = ("closest", "directions", "classes")
    seed: int = 0
    splits: dict[str, list[str]] = field(default_factory=dict)  # empty: split file / KITTI360Pose

    def __post_init__(self) -> None:
        ratio = self.cell_size_m / self.cell_stride_m
        if self.cell_size_m <= 0 or self.cell_stride_m <= 0:
            raise ConfigError("cell_size_m and cell_stride_m must be positive")
        if (
            abs(self.cell_size_m * 1000 - round(self.cell_size_m * 1000)) > 1e-6
            or abs(self.cell_stride_m * 1000 - round(self.cell_stride_m * 1000)) > 1e-6
        ):
            raise ConfigError("cell_size_m and cell_stride_m must be whole millimetres")
        if ratio < 1:
            raise ConfigError("cell_stride_m must not exceed cell_size_m (cells would leave gaps)")
        unknown = set(self.strategies) - {"closest", "directions", "classes"}
        if unknown or not self.strategies:
            raise ConfigError(f"strategies: unknown {sorted(unknown)}")
        if self.num_hints < 1:
            raise ConfigError("num_hints must be at least 1")
        if self.positions_per_location < 1:
            raise ConfigError("positions_per_location must be at least 1")


@dataclass(frozen=True)
class PointNetConfig:
    """PointNet++ backbone (single-scale grouping); points in each object's unit sphere."""

    num_points: int = 256  # points sampled per object
    centers: tuple[int, ...] = (64, 16)  # per set-abstraction level
    radii: tuple[float, ...] = (0.25, 0.5)
    neighbors: tuple[int, ...] = (32, 32)
    widths: tuple[tuple[int, ...], ...] = ((32, 32, 64), (64, 64, 128))
    global_widths: tuple[int, ...] = (128, 256)
    feature_dim: int = 256

    def __post_init__(self) -> None:
        n = len(self.centers)
        if not (len(self.radii) == len(self.neighbors) == len(self.widths) == n):
            raise ConfigError("centers, radii, neighbors and widths need one entry per level")


@dataclass(frozen=True)
class PretrainConfig:
    """PointNet++ pretraining on object classification (paper: Adam, lr 0.003, batch 32)."""

    model: PointNetConfig = PointNetConfig()
    epochs: int = 8
    batch_size: int = 32
    lr: float = 0.003
    max_objects: int = 20000  # training objects sampled per epoch (class-balanced)
    rotations: int = 4  # cached feature sets, one per rotation about z (augmentation)
    seed: int = 0
    device: str = "cpu"


PRETRAIN_PRESETS: dict[str, PretrainConfig] = {
    "paper": PretrainConfig(),
    # Three set-abstraction levels, as the paper's backbone, and a larger batch.
    "best": PretrainConfig(
        model=PointNetConfig(
            centers=(128, 32, 8),
            radii=(0.2, 0.4, 0.8),
            neighbors=(32, 32, 16),
            widths=((32, 32, 64), (64, 64, 128), (128, 128, 256)),
            global_widths=(256, 256),
        ),
        batch_size=64,
    ),
}


@dataclass(frozen=True)
class CoarseModelConfig:
    dim: int = 256
    cell_encoder: str = "edgeconv"  # edgeconv | transformer
    # the transformer's attention biased by each pair of instances' offset (learned per head)
    relative_positions: bool = False
    text_encoder: str = "lstm"  # lstm | sentence (frozen MiniLM per hint + trained head)
    # how the LSTM text encoder makes a description: all hints' words as one sequence
    # through one LSTM (the paper's "complete position description", its code), each hint
    # through the word LSTM and a second LSTM over the hints, or a transformer where the
    # hints attend to each other, then max pooling (later methods)
    hint_aggregation: str = "lstm"  # joined | lstm | transformer (models/text.py)
    edgeconv_k: int = 8
    # The published code's object and cell layers (models/instance.py, models/coarse.py
    # ``Published*``): BatchNorm and ReLU after every linear layer, the object's three
    # embeddings and the object embedding normalised, a two-layer head after the pooling.
    published_layers: bool = False
    layers: int = 2
    size_embedding: bool = False  # instance log extent and point count
    sentence_dim: int = 384
    loss: str = "ranking"  # ranking | infonce
    margin: float = 0.35  # of the ranking loss
    initial_temperature: float = 1.0  # the learned InfoNCE temperature starts here...
    temperature_floor: float = 0.1  # ...and never goes below this

    def __post_init__(self) -> None:
        if self.loss not in ("ranking", "infonce"):
            raise ConfigError(f"loss: {self.loss!r} is not ranking or infonce")
        if not 0 < self.temperature_floor <= self.initial_temperature:
            raise ConfigError("temperatures: need 0 < temperature_floor <= initial_temperature")
        if self.cell_encoder not in ("edgeconv", "transformer"):
            raise ConfigError(f"cell_encoder: {self.cell_encoder!r} is not edgeconv or transformer")
        if self.text_encoder not in ("lstm", "sentence"):
            raise ConfigError(f"text_encoder: {self.text_encoder!r} is not lstm or sentence")
        if self.published_layers and (self.cell_encoder != "edgeconv" or self.size_embedding):
            raise ConfigError("published_layers: EdgeConv without size embeddings only")
        if self.relative_positions and self.cell_encoder != "transformer":
            raise ConfigError("relative_positions: only the transformer cell encoder has them")
        if self.hint_aggregation not in ("joined", "lstm", "transformer"):
            raise ConfigError(
                f"hint_aggregation: {self.hint_aggregation!r} is not joined, lstm or transformer"
            )
        if self.hint_aggregation != "lstm" and self.text_encoder != "lstm":
            raise ConfigError("hint_aggregation: only the lstm text encoder has it")


def _check_schedule(conf) -> None:
    kinds = (
        ("constant", "cosine", "low_warmup")
        if hasattr(conf, "warmup_lr")
        else ("constant", "cosine")
    )
    if conf.schedule not in kinds:
        raise ConfigError(f"schedule: {conf.schedule!r} is not one of {', '.join(kinds)}")
    if not 0.0 <= conf.warmup_epochs <= conf.epochs:
        raise ConfigError(f"warmup_epochs: {conf.warmup_epochs} is not in [0, epochs]")


def _check_shares(
    conf, names=("phrasing_share", "omit_color", "omit_relation", "people_share")
) -> None:
    for name in names:
        value = getattr(conf, name)
        if not 0.0 <= value <= 1.0:
            raise ConfigError(f"{name}: {value} is not in [0, 1]")


@dataclass(frozen=True)
class CoarseConfig:
    """Text-to-cell retrieval training (paper: Adam, batch 64, lr 1e-3, margin 0.35)."""

    model: CoarseModelConfig = CoarseModelConfig()
    hard_negatives: float = 0.0  # share of batches drawn from neighbouring cells
    epochs: int = 8  # the paper's 16, halved for 2 CPU cores
    batch_size: int = 64
    lr: float = 1e-3
    augment: bool = True  # hint shuffling, cell flips with direction words, instance rotation
    # People give 2 to 8 hints: > 0 trains each batch on a random number of hints from this
    # to all of a description's, a random subset of them (0: always all).
    min_hints: int = 0
    # Share of each batch's descriptions rewritten in a person's words by the training
    # phrasing generator (``language.phrasing.training``, one sentence per hint), for
    # models that read raw sentences (0: the template only).
    phrasing_share: float = 0.0
    # Shares of the training hints whose colour, or direction, is left out as people leave
    # them out: the hint then reads as the reader writes it ("The pose is west of a pole.",
    # "The pose is near a gray pole.").
    omit_color: float = 0.0
    omit_relation: float = 0.0
    # Share of each batch's descriptions whose hints are said as people say them
    # (``language.people``, fitted on the development descriptions): each keeps its colour
    # and its direction with the probability that people give one to an object of its
    # class (a colour for most buildings, for almost no tree or road).
    people_share: float = 0.0
    # Learning rate: "constant" (the paper), or "cosine": a linear warm-up over the first
    # ``warmup_epochs`` and a cosine decay to zero over the rest.
    schedule: str = "constant"
    warmup_epochs: float = 0.0
    seed: int = 0
    device: str = "cpu"

    def __post_init__(self) -> None:
        _check_shares(self)
        _check_schedule(self)


COARSE_PRESETS: dict[str, CoarseConfig] = {
    # The published code's choices (docs/training.md, "Where paper departs from the paper"):
    # the hints joined into one sequence through one LSTM, its object and cell layers.
    "paper": CoarseConfig(
        model=CoarseModelConfig(hint_aggregation="joined", published_layers=True)
    ),
    # Chosen on the full synthetic city's validation split (docs/training.md, "Why the
    # presets are as they are"): symmetric InfoNCE with a learned temperature from 0.2
    # (floor 0.05) beat the ranking loss, the MiniLM text head, the transformer cell
    # encoder and hard negatives; hints with their colour or direction left out now and
    # then (as people leave them out) beat the template alone on template and free text
    # both; a warm-up epoch and a cosine decay beat the constant rate and take a seed that
    # learned slowly at the constant rate as fast as the others.
    "best": CoarseConfig(
        model=CoarseModelConfig(loss="infonce", initial_temperature=0.2, temperature_floor=0.05),
        omit_color=0.2,
        omit_relation=0.1,
        schedule="cosine",
        warmup_epochs=1.0,
    ),
}


@dataclass(frozen=True)
class FineModelConfig:
    dim: int = 128
    kind: str = "matcher"  # matcher (paper: attention + optimal transport) | regressor
    text_encoder: str = "lstm"  # lstm | sentence
    blocks: int = 2
    sinkhorn_iterations: int = 50
    threshold: float = 0.2
    max_instances: int = 16  # the cell's instances are cut or padded to this many
    # Which instances a cell with more than max_instances keeps (inputs.database.cell_order):
    # "hinted_classes", those of a class a hint names first, each class largest first; or
    # "stored_order", as the published code cuts: the first in its cells' stored order
    # (instances first, vegetation and terrain last), where a hinted object may be cut off;
    # in training the hinted instances first, then the others in that order.
    keep: str = "hinted_classes"
    size_embedding: bool = False
    sentence_dim: int = 384
    offset_weight: float = 1.0  # matcher: weight of the translation MSE next to matching
    # The published code's fine model (models/fine.py ``PublishedHintMatcher``): its object
    # layers (as the coarse ``published_layers``), hints as the mean of the LSTM's states,
    # ``blocks`` pairs of SuperGlue layers (it has 6), mutual matches, and the translation
    # MSE over every hint (with ``offset_weight`` 5).
    published_layers: bool = False

    def __post_init__(self) -> None:
        if self.kind not in ("matcher", "regressor"):
            raise ConfigError(f"kind: {self.kind!r} is not matcher or regressor")
        if self.text_encoder not in ("lstm", "sentence"):
            raise ConfigError(f"text_encoder: {self.text_encoder!r} is not lstm or sentence")
        if self.keep not in ("hinted_classes", "stored_order"):
            raise ConfigError(f"keep: {self.keep!r} is not hinted_classes or stored_order")
        if self.published_layers and (
            self.kind != "matcher" or self.text_encoder != "lstm" or self.size_embedding
        ):
            raise ConfigError("published_layers: the matcher with the LSTM text encoder only")


@dataclass(frozen=True)
class FineConfig:
    """Position refinement training (paper: Adam, batch 32, lr 3e-4, 16 epochs)."""

    model: FineModelConfig = FineModelConfig()
    epochs: int = 12  # the paper's 16, cut for 2 CPU cores
    batch_size: int = 32
    lr: float = 3e-4
    augment: bool = True  # instance rotation (the paper uses no description augmentation here)
    min_hints: int = 0  # as in CoarseConfig
    phrasing_share: float = 0.0  # as in CoarseConfig
    omit_color: float = 0.0  # as in CoarseConfig
    omit_relation: float = 0.0
    people_share: float = 0.0  # as in CoarseConfig
    # as in CoarseConfig, or "low_warmup": the first ``warmup_epochs`` at ``warmup_lr``,
    # then ``lr`` (the published code: 3 epochs at 1e-5)
    schedule: str = "constant"
    warmup_epochs: float = 0.0
    warmup_lr: float = 1e-5
    seed: int = 0
    device: str = "cpu"

    def __post_init__(self) -> None:
        _check_shares(self)
        _check_schedule(self)


FINE_PRESETS: dict[str, FineConfig] = {
    # The published code's fine model: 6 pairs of self- and cross-attention layers, the
    # translation's squared error 5 times over every hint, 3 epochs at 1e-5 first, and a
    # crowded cell cut as the published code cuts it.
    "paper": FineConfig(
        model=FineModelConfig(
            published_layers=True, blocks=6, offset_weight=5.0, keep="stored_order"
        ),
        schedule="low_warmup",
        warmup_epochs=3.0,
    ),
    # The matching-free regressor lost to the paper's matcher on the full city's
    # validation split (docs/training.md, "Why the presets are as they are"); hints with
    # their colour or direction left out as in the coarse preset; 10 epochs, as epochs 11
    # and 12 gained nothing on validation and the cosine schedule lost.
    "best": FineConfig(epochs=10, omit_color=0.2, omit_relation=0.1),
}


@dataclass(frozen=True)
class CalibrateConfig:
    """Fitting how sure an answer is (``evaluation.calibrate``) on the validation split:
    its descriptions in the template, and rewritten by the training phrasing generator
    (never the held-out one, which the evaluation uses) with a random ``min_hints``..all
    of their hints, as people give fewer."""

    distances_m: tuple[float, ...] = (5.0, 10.0)
    phrasings: tuple[str, ...] = ("template", "training")
    min_hints: int = 2
    # Share of the rewritten hints said without their colour, as people leave it out (the
    # share ``best`` trains with); the template descriptions keep all of theirs.
    omit_color: float = 0.2
    batch_size: int = 512
    seed: int = 0
    device: str = "cpu"

    def __post_init__(self) -> None:
        _check_shares(self, ("omit_color",))
        if not self.distances_m or min(self.distances_m) <= 0:
            raise ConfigError("distances_m: give positive distances")
        unknown = set(self.phrasings) - {"template", "training"}
        if unknown or not self.phrasings:
            raise ConfigError(f"phrasings: unknown {sorted(unknown)}; use template, training")
        if self.min_hints < 1:
            raise ConfigError("min_hints must be at least 1")


@dataclass(frozen=True)
class EvaluateConfig:
    """Evaluation of the pipeline on a split (Text2Pos Sec. 5)."""

    top_k: tuple[int, ...] = (1, 5, 10)
    thresholds_m: tuple[float, ...] = (5.0, 10.0, 15.0)
    fine_thresholds_m: tuple[float, ...] = (2.0, 5.0, 10.0)  # the fine-stage ablation
    ablations: bool = False  # oracle and random variants, fine-stage ablation
    phrasing: str = "template"  # template | free (also every description held-out rewritten)
    # free: the share of colours the second held-out rewriting leaves out (the first says
    # every colour; phrasing.HELD_OUT_OMIT_COLOR; 0: no second rewriting)
    free_omit_color: float = 0.15
    num_hints: int = 0  # > 0: only the first num_hints hints of each description (0: all)
    num_examples: int = 3  # successes and as many failures in the top-3 figure
    batch_size: int = 512
    seed: int = 0
    device: str = "cpu"

    def __post_init__(self) -> None:
        if not self.top_k or min(self.top_k) < 1:
            raise ConfigError("top_k: give whole numbers of at least 1")
        if not self.thresholds_m or min(self.thresholds_m) <= 0:
            raise ConfigError("thresholds_m: give positive distances")
        if self.phrasing not in ("template", "free"):
            raise ConfigError(f"phrasing: {self.phrasing!r} is not template or free")
        _check_shares(self, ("free_omit_color",))
