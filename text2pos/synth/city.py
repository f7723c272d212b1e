"""The procedural city: streets lined with the KITTI360Pose classes, scanned like a mobile
mapping vehicle would (dense next to the street, sparser further away).

Every street draws from a few shared *styles* (road and sidewalk widths, lamp spacing,
facade palette, what stands on its lots), so many places look alike, as in a real city.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from text2pos.config import SynthConfig
from text2pos.labels import LABEL_IDS, SMALL_INSTANCE_CLASSES, STUFF_CLASSES
from text2pos.synth.streets import Streets

# Base colours (RGB 0-255); each object jitters its own, each point adds noise.
FACADES = np.array(
    [
        [176, 170, 150],  # beige
        [214, 214, 205],  # white
        [140, 140, 130],  # gray
        [105, 108, 98],  # dark
        [150, 120, 100],  # brick-ish
        [190, 186, 160],  # sand
    ],
    dtype=float,
)
# Each piece of an object class draws one of its class's base colours: streets differ in
# asphalt, sidewalks in paving, trees in foliage.
PALETTES = {
    "road": [(62, 63, 62), (82, 84, 80), (45, 47, 44), (104, 104, 100)],
    "sidewalk": [(128, 128, 122), (170, 168, 155), (108, 111, 102), (205, 205, 198)],
    "parking": [(98, 99, 96), (130, 131, 126), (72, 75, 70)],
    "terrain": [(96, 102, 72), (70, 82, 55), (122, 118, 92), (60, 68, 50)],
    "vegetation": [(52, 66, 42), (38, 48, 34), (72, 88, 58), (88, 94, 78), (28, 32, 26)],
    "wall": [(168, 165, 150), (205, 204, 192), (120, 121, 111), (92, 94, 86)],
    "fence": [(70, 72, 66), (40, 41, 38), (132, 133, 126)],
    "guard rail": [(150, 152, 148), (118, 120, 114)],
    "pole": [(120, 122, 118), (70, 72, 70), (160, 160, 150)],
    "smallpole": [(90, 92, 88), (40, 40, 38), (140, 140, 130)],
    "lamp": [(80, 82, 80), (130, 132, 126), (45, 46, 44)],
    "traffic light": [(35, 36, 34), (60, 62, 58)],
    "traffic sign": [(150, 150, 160), (110, 112, 108), (200, 200, 205)],
    "trash bin": [(60, 80, 60), (40, 42, 40), (120, 124, 118)],
    "box": [(140, 145, 135), (90, 95, 85), (190, 190, 180)],
    "vending machine": [(180, 60, 50), (200, 200, 195), (50, 50, 55)],
    "stop": [(110, 115, 120), (160, 162, 160)],
    "garage": [(200, 200, 190), (140, 138, 130), (170, 165, 150)],
}


@dataclass(frozen=True)
class Style:
    road_half_width_m: float
    sidewalk_width_m: float
    lamp_spacing_m: float
    lamps_both_sides: bool
    tree_spacing_m: float  # 0: no avenue trees
    palette: tuple[int, ...]  # facade colour indices
    lot_weights: tuple[float, ...]  # building, garden, parking, open
    guard_rail: bool
    hedge: bool


def make_styles(rng: np.random.Generator, count: int) -> list[Style]:
    styles = []
    for _ in range(count):
        styles.append(
            Style(
                road_half_width_m=float(rng.choice([3.0, 3.5, 4.5, 5.5])),
                sidewalk_width_m=float(rng.choice([2.0, 2.5, 3.5])),
                lamp_spacing_m=float(rng.choice([22.0, 28.0, 35.0])),
                lamps_both_sides=bool(rng.random() < 0.5),
                tree_spacing_m=float(rng.choice([0.0, 9.0, 12.0])),
                palette=tuple(int(i) for i in rng.choice(len(FACADES), 2, replace=False)),
                lot_weights=tuple(rng.dirichlet([3.0, 1.5, 1.0, 0.7])),
                guard_rail=bool(rng.random() < 0.25),
                hedge=bool(rng.random() < 0.5),
            )
        )
    return styles


# Each realism option that draws draws from a random stream of its own, so that turning
# one on changes what it names and leaves every other draw of the city as it was; the
# numbers seed the streams and stay fixed (3 was a stream shared materials never drew).
REALISM_STREAMS = {"houses": 0, "bushes": 1, "lighting": 3, "cars": 4, "crowns": 5, "sun": 6}


@dataclass
class PointSet:
    """Points being collected for one district, with label and instance per point.

    ``streams``: one generator per realism option (``REALISM_STREAMS``); ``later``: points
    added after all others (bushes), so that the points before keep their order and draws.
    """

    rng: np.random.Generator
    conf: SynthConfig = SynthConfig()
    streams: dict[str, np.random.Generator] = field(default_factory=dict)
    xyz: list[np.ndarray] = field(default_factory=list)
    rgb: list[np.ndarray] = field(default_factory=list)
    semantic: list[np.ndarray] = field(default_factory=list)
    instance: list[np.ndarray] = field(default_factory=list)
    later: list[tuple] = field(default_factory=list)
    counters: dict[str, int] = field(default_factory=dict)

    def add(
        self,
        points: np.ndarray,
        label: str,
        color,
        instance: bool,
        parts: np.ndarray | None = None,
        part_colors: np.ndarray | None = None,
        later: tuple[np.ndarray, np.random.Generator] | None = None,
    ) -> None:
        """Add one object (or one piece of a stuff class); ``color`` None: from the palette.

        ``parts`` (N,) and ``part_colors`` (P, 3): the object is P instances (houses of
        one row), point i of part ``parts[i]``, each with its own colour. ``later``: more
        points of the same object and colour, added after all others (their noise drawn
        from the given stream), so that a realism option leaves every other draw as it was.
        """
        if len(points) == 0:
            return
        semantic = LABEL_IDS[label]
        num_parts = 1 if parts is None else len(part_colors)
        if instance:
            k = self.counters.get(label, 0)
            self.counters[label] = k + num_parts
            ids = semantic * 1000 + k + 1 + (0 if parts is None else parts)
        else:
            ids = semantic * 1000
        if color is None:
            palette = PALETTES[label]
            pick = self.rng.integers(len(palette))
            color = palette[0 if self.conf.shared_materials else pick]
        jitter = self.rng.normal(0, 6, 3)
        noise = self.rng.normal(0, 7, (len(points), 3))
        if parts is None:
            base = np.asarray(color, dtype=float) + jitter
            light = self._light(1)[0]
        else:
            own = self.streams["houses"].normal(0, 6, (num_parts, 3))
            base = (np.asarray(part_colors, dtype=float) + own + jitter)[parts]
            light = self._light(num_parts)[parts, None]
        rgb = (base + noise) * light
        self.xyz.append(points.astype(np.float64))
        self.rgb.append(np.clip(rgb, 0, 255).astype(np.uint8))
        self.semantic.append(np.full(len(points), semantic, np.int32))
        self.instance.append(np.broadcast_to(np.asarray(ids, np.int32), len(points)).copy())
        if later is not None and len(later[0]) and parts is None:
            extra, stream = later
            rgb = (base + stream.normal(0, 7, (len(extra), 3))) * light
            self.later.append(
                (
                    extra.astype(np.float64),
                    np.clip(rgb, 0, 255).astype(np.uint8),
                    np.full(len(extra), semantic, np.int32),
                    np.full(len(extra), ids, np.int32),
                )
            )

    def _light(self, count: int) -> np.ndarray:
        if self.conf.lighting_sigma <= 0:
            return np.ones(count)
        return np.exp(self.streams["lighting"].normal(0, self.conf.lighting_sigma, count))

    def add_later(self, points: np.ndarray, label: str, rng: np.random.Generator) -> None:
        """Add a stuff piece after all other points, its colour drawn from ``rng``."""
        palette = PALETTES[label]
        color = np.asarray(palette[0 if self.conf.shared_materials else rng.integers(len(palette))])
        rgb = color + rng.normal(0, 6, 3) + rng.normal(0, 7, (len(points), 3))
        rgb = rgb * self._light(1)[0]
        semantic = LABEL_IDS[label]
        self.later.append(
            (
                points.astype(np.float64),
                np.clip(rgb, 0, 255).astype(np.uint8),
                np.full(len(points), semantic, np.int32),
                np.full(len(points), semantic * 1000, np.int32),
            )
        )

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        later = list(zip(*self.later)) if self.later else [(), (), (), ()]
        return tuple(
            np.concatenate([*now, *after])
            for now, after in zip((self.xyz, self.rgb, self.semantic, self.instance), later)
        )


def _strip(rng, line, d0, d1, density, z=0.0, z_noise=0.02) -> np.ndarray:
    """Points on a horizontal strip between offsets d0 and d1 (left is positive) of a line."""
    seg = np.diff(line, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    normal = np.stack([-seg[:, 1], seg[:, 0]], axis=1) / np.maximum(seg_len, 1e-9)[:, None]
    n = rng.poisson(seg_len * abs(d1 - d0) * density)
    idx = np.repeat(np.arange(len(seg)), n)
    t = rng.random(len(idx))[:, None]
    u = rng.uniform(min(d0, d1), max(d0, d1), len(idx))[:, None]
    xy = line[idx] + seg[idx] * t + normal[idx] * u
    zz = z + rng.normal(0, z_noise, len(idx))
    return np.column_stack([xy, zz])


def _wall(rng, a, b, z0, z1, density) -> np.ndarray:
    """Points on a vertical rectangle over the segment a-b."""
    length = float(np.linalg.norm(b - a))
    n = rng.poisson(length * (z1 - z0) * density)
    t = rng.random(n)[:, None]
    xy = a + (b - a) * t
    return np.column_stack([xy, rng.uniform(z0, z1, n)])


def _box(rng, center, direction, size, z0, density, top: bool = True) -> np.ndarray:
    """Points on the four sides (and the top) of an oriented box (size: along, across, up)."""
    d = np.asarray(direction) / (np.linalg.norm(direction) + 1e-9)
    n = np.array([-d[1], d[0]])
    hl, hw = size[0] / 2, size[1] / 2
    corners = [center + d * hl + n * hw, center - d * hl + n * hw]
    corners += [center - d * hl - n * hw, center + d * hl - n * hw]
    sides = [
        _wall(rng, corners[i], corners[(i + 1) % 4], z0, z0 + size[2], density) for i in range(4)
    ]
    m = rng.poisson(size[0] * size[1] * density) if top else 0
    roof = center + d * rng.uniform(-hl, hl, m)[:, None] + n * rng.uniform(-hw, hw, m)[:, None]
    sides.append(np.column_stack([roof, np.full(m, z0 + size[2])]))
    return np.concatenate(sides)


def _cylinder(rng, center, radius, z0, z1, density) -> np.ndarray:
    n = rng.poisson(2 * np.pi * radius * (z1 - z0) * density)
    angle = rng.uniform(0, 2 * np.pi, n)
    xy = center + radius * np.column_stack([np.cos(angle), np.sin(angle)])
    return np.column_stack([xy, rng.uniform(z0, z1, n)])


def _crown(rng, center, radius, z, density, count: int | None = None) -> np.ndarray:
    """A noisy ellipsoid surface, as a tree crown appears in a scan (``count`` points, or
    as many as ``density`` per m^2 gives)."""
    n = rng.poisson(4 * np.pi * radius**2 * density) if count is None else count
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    v *= radius * rng.uniform(0.75, 1.0, (n, 1))
    v[:, 2] *= 0.85
    return v + np.array([center[0], center[1], z])


def _tree_crown(
    points: PointSet, rng, center, radius, trunk_m, density
) -> tuple[np.ndarray, tuple[np.ndarray, np.random.Generator] | None]:
    """The crown of a street or garden tree on a trunk ``trunk_m`` high, and the points to
    add after all others (``PointSet.add``'s ``later``). With ``street_tree_crown_m`` set,
    the crown is that wide (mean, +-20 %, never narrower than the default) and drawn from its
    own stream: its first points take the default crown's place in the order, so that
    every other draw of the city stays; the rest come later."""
    crown = _crown(rng, center, radius, trunk_m + radius, density)
    width = points.conf.street_tree_crown_m
    if width <= 0:
        return crown, None
    own = points.streams["crowns"]
    radius = max(width / 2 * own.uniform(0.8, 1.2), radius)
    count = max(len(crown), own.poisson(4 * np.pi * radius**2 * density))
    wide = _crown(own, center, radius, trunk_m + radius, density, count)
    return wide[: len(crown)], (wide[len(crown) :], own)


def _along(line: np.ndarray, s: np.ndarray, offset: float) -> tuple[np.ndarray, np.ndarray]:
    """Positions at arc lengths s and ``offset`` metres to the left; and the tangents."""
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))])
    x, y = np.interp(s, arc, line[:, 0]), np.interp(s, arc, line[:, 1])
    ds = 0.5
    x2, y2 = np.interp(s + ds, arc, line[:, 0]), np.interp(s + ds, arc, line[:, 1])
    x1, y1 = np.interp(s - ds, arc, line[:, 0]), np.interp(s - ds, arc, line[:, 1])
    tangent = np.column_stack([x2 - x1, y2 - y1])
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True) + 1e-9
    normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
    return np.column_stack([x, y]) + offset * normal, tangent


def _line_length(line: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(line, axis=0), axis=1).sum())


def build_street(points: PointSet, rng, line: np.ndarray, style: Style, density: float) -> None:
    """Road, sidewalks, lots and furniture along one street (both sides)."""
    length = _line_length(line)
    hw, sw = style.road_half_width_m, style.sidewalk_width_m
    points.add(_strip(rng, line, -hw, hw, density), "road", None, False)
    for side in (1.0, -1.0):
        kerb = side * hw
        outer = side * (hw + sw)
        points.add(_strip(rng, line, kerb, outer, density, z=0.15), "sidewalk", None, False)
        if style.guard_rail and side > 0:
            rail = _offset_wall(rng, line, kerb * 0.98, 0.4, 0.8, density * 2)
            points.add(rail, "guard rail", None, False)
        # Lamps at a fixed spacing: the same pattern on every street of a style.
        if side > 0 or style.lamps_both_sides:
            s = np.arange(style.lamp_spacing_m / 2, length - 2, style.lamp_spacing_m)
            pos, tangent = _along(line, s, kerb + side * 0.5)
            for p, t in zip(pos, tangent):
                pole = _cylinder(rng, p, 0.12, 0.0, 6.5, density * 6)
                head = _box(
                    rng,
                    p - side * 0.9 * np.array([-t[1], t[0]]),
                    t,
                    (0.5, 1.6, 0.25),
                    6.3,
                    density * 6,
                )
                points.add(np.concatenate([pole, head]), "lamp", None, True)
        # Avenue trees in the sidewalk.
        if style.tree_spacing_m > 0:
            s = np.arange(style.tree_spacing_m / 2 + 3, length - 3, style.tree_spacing_m)
            s = s + rng.uniform(-1.5, 1.5, len(s))
            pos, _ = _along(line, s, kerb + side * sw * 0.6)
            for p in pos:
                radius = rng.uniform(2.0, 3.2)
                trunk = _cylinder(rng, p, 0.2, 0.0, 2.5, density * 3)
                crown, later = _tree_crown(points, rng, p, radius, 2.5, density * 2)
                points.add(np.concatenate([trunk, crown]), "vegetation", None, False, later=later)
        # Sparse furniture: poles, small poles, trash bins, electric boxes, vending machines.
        s_all = rng.uniform(3, max(length - 3, 3.1), rng.poisson(length / 18))
        kinds = rng.choice(
            ["pole", "smallpole", "trash bin", "box", "vending machine", "stop", "traffic sign"],
            size=len(s_all),
            p=[0.24, 0.22, 0.18, 0.16, 0.04, 0.06, 0.10],
        )
        pos, tangent = _along(line, s_all, kerb + side * rng.uniform(0.4, 1.0))
        for kind, p, t in zip(kinds, pos, tangent):
            points.add(_furniture(rng, kind, p, t, density), kind, None, True)
        _lots(points, rng, line, length, side, hw + sw, style, density)


def _furniture(rng, kind: str, p: np.ndarray, t: np.ndarray, density: float) -> np.ndarray:
    if kind == "pole":
        return _cylinder(rng, p, 0.1, 0.0, rng.uniform(3.0, 5.0), density * 8)
    if kind == "smallpole":
        return _cylinder(rng, p, 0.07, 0.0, rng.uniform(0.8, 1.2), density * 14)
    if kind == "trash bin":
        return _cylinder(rng, p, 0.3, 0.0, 1.0, density * 6)
    if kind == "box":
        return _box(rng, p, t, (0.7, 0.4, 1.3), 0.0, density * 5)
    if kind == "vending machine":
        return _box(rng, p, t, (1.0, 0.8, 1.9), 0.0, density * 5)
    if kind == "stop":
        return _box(rng, p, t, (3.5, 1.5, 2.5), 0.0, density * 2)
    # traffic sign: a post and a plate
    post = _cylinder(rng, p, 0.05, 0.0, 2.4, density * 10)
    plate = _box(rng, p, t, (0.05, 0.7, 0.7), 2.2, density * 10)
    return np.concatenate([post, plate])


def _lots(points: PointSet, rng, line, length, side, front, style: Style, density) -> None:
    """Lots of 12-40 m along one side of a street: a building, a garden, a parking or open
    terrain, with walls, fences or hedges at the front."""
    corner = front + 2.0  # keep junction corners free for the crossing street's lots
    s0 = corner
    while s0 < length - corner - 6:
        lot = min(rng.uniform(12, 40), length - corner - s0)
        kind = rng.choice(4, p=np.asarray(style.lot_weights))
        mid = np.array([s0 + lot / 2])
        sub = _sub_line(line, s0, s0 + lot)
        if kind == 0:  # building, set back 0-4 m, with a small front yard
            setback = rng.uniform(0.0, 4.0)
            depth = rng.uniform(10, 18)
            height = rng.uniform(7, 24)
            c, t = _along(line, mid, side * (front + setback + depth / 2))
            color = FACADES[rng.choice(style.palette)]
            facade = _box(
                rng, c[0], t[0], (lot - 1.0, depth, height), 0.0, density * 0.8, top=False
            )
            if points.conf.house_width_m > 0:
                parts, colors = _houses(points, facade, c[0], t[0], lot - 1.0, style)
                points.add(facade, "building", color, True, parts, colors)
            else:
                points.add(facade, "building", color, True)
            if setback > 1.5:
                points.add(
                    _strip(rng, sub, side * front, side * (front + setback), density),
                    "terrain",
                    None,
                    False,
                )
                _bushes(points, line, s0, lot, side, front, setback, density)
        elif kind == 1:  # garden: terrain, a tree or two, hedge or fence at the front
            depth = rng.uniform(8, 20)
            points.add(
                _strip(rng, sub, side * front, side * (front + depth), density),
                "terrain",
                None,
                False,
            )
            for _ in range(rng.integers(0, 3)):
                c, _ = _along(
                    line,
                    np.array([s0 + rng.uniform(3, max(lot - 3, 3.1))]),
                    side * (front + rng.uniform(3, depth)),
                )
                radius = rng.uniform(1.8, 3.5)
                trunk = _cylinder(rng, c[0], 0.25, 0, 2.5, density * 3)
                crown, later = _tree_crown(points, rng, c[0], radius, 2.5, density * 2)
                points.add(np.concatenate([trunk, crown]), "vegetation", None, False, later=later)
            _boundary(points, rng, sub, side * (front + 0.3), style, density)
            _bushes(points, line, s0, lot, side, front, depth, density)
        elif kind == 2:  # parking, sometimes with a garage at the back
            depth = rng.uniform(8, 16)
            points.add(
                _strip(rng, sub, side * front, side * (front + depth), density),
                "parking",
                None,
                False,
            )
            if rng.random() < 0.5 and lot > 8:
                c, t = _along(line, mid, side * (front + depth + 3.0))
                garage = _box(rng, c[0], t[0], (min(lot - 2, 9.0), 6.0, 2.8), 0.0, density * 1.5)
                points.add(garage, "garage", None, True)
        else:  # open terrain with a wall at the front
            depth = rng.uniform(6, 14)
            points.add(
                _strip(rng, sub, side * front, side * (front + depth), density),
                "terrain",
                None,
                False,
            )
            pts = _offset_wall(
                rng, sub, side * (front + 0.2), 0.0, rng.uniform(1.0, 2.2), density * 2
            )
            points.add(pts, "wall", None, False)
            _bushes(points, line, s0, lot, side, front, depth, density)
        if kind != 0 and rng.random() < 0.6:  # a building of the next row, seen across the lot
            back = front + rng.uniform(14, 22)
            depth = rng.uniform(8, 14)
            c, t = _along(line, mid, side * (back + depth / 2))
            color = FACADES[rng.choice(style.palette)]
            facade = _box(
                rng,
                c[0],
                t[0],
                (lot - 2.0, depth, rng.uniform(6, 18)),
                0.0,
                density * 0.8,
                top=False,
            )
            points.add(facade, "building", color, True)
        elif kind == 0 and rng.random() < 0.3:  # a tall tree behind the building
            c, _ = _along(line, mid + rng.uniform(-lot / 3, lot / 3), side * (front + 24.0))
            radius = rng.uniform(3.0, 4.5)
            tree = np.concatenate(
                [
                    _cylinder(rng, c[0], 0.3, 0, 4.0, density * 3),
                    _crown(rng, c[0], radius, 4.0 + radius, density * 2),
                ]
            )
            points.add(tree, "vegetation", None, False)
        s0 += lot


def _houses(points: PointSet, facade, center, tangent, length, style: Style):
    """A row of houses along a facade: each point's house (N,) and the houses' colours
    (P, 3), from the style's palette. Widths vary by a third around ``house_width_m``."""
    rng = points.streams["houses"]
    width = points.conf.house_width_m
    cuts, s = [], width * rng.uniform(0.67, 1.33)
    while s < length - 0.5 * width:
        cuts.append(s)
        s += width * rng.uniform(0.67, 1.33)
    along = (facade[:, :2] - center) @ (np.asarray(tangent) / np.linalg.norm(tangent))
    parts = np.searchsorted(np.asarray(cuts) - length / 2, along)
    colors = FACADES[rng.choice(style.palette, len(cuts) + 1)]
    return parts, colors


def _bushes(points: PointSet, line, s0, lot, side, front, depth, density) -> None:
    """Bushes and shrubs in the open part of a lot (between ``front`` and ``front +
    depth`` from the street's centre line), as many as ``bushes_per_lot`` on average."""
    mean = points.conf.bushes_per_lot
    if mean <= 0 or depth < 1.5:
        return
    rng = points.streams["bushes"]
    for _ in range(rng.poisson(mean)):
        c, _ = _along(
            line,
            np.array([s0 + rng.uniform(1.0, max(lot - 1.0, 1.1))]),
            side * (front + rng.uniform(0.7, depth - 0.7)),
        )
        # big enough to stay an object: KITTI360Pose keeps vegetation of >= 250 points
        # after 0.25 m voxels, some 16 m^2 of scanned surface
        radius = rng.uniform(1.2, 2.5)
        points.add_later(_crown(rng, c[0], radius, radius * 0.7, density * 3), "vegetation", rng)


def parked_cars(streets_lines, styles, rng: np.random.Generator, share: float) -> np.ndarray:
    """Cars parked along the kerbs of the given streets: (K, 6) rows ``x, y, tx, ty, nx,
    ny``, the car's centre, its heading and the unit normal pointing away from the road.
    Parking places are 6 m apart along each kerb, 8 m clear of the junctions."""
    cars = []
    for line, style in zip(streets_lines, styles):
        length = _line_length(line)
        s = np.arange(8.0, length - 8.0, 6.0)
        for side in (1.0, -1.0):
            taken = s[rng.random(len(s)) < share]
            if not len(taken):
                continue
            pos, tangent = _along(line, taken, side * (style.road_half_width_m - 1.0))
            normal = side * np.column_stack([-tangent[:, 1], tangent[:, 0]])
            cars.append(np.column_stack([pos, tangent, normal]))
    return np.concatenate(cars) if cars else np.zeros((0, 6))


def hidden_by_cars(xyz: np.ndarray, ground_z: float, cars: np.ndarray) -> np.ndarray:
    """Points the parked ``cars`` hid from the scanner (bool, N): everything under a car
    (4.6 x 1.9 m, up to 1.6 m high) and the ground (up to 0.3 m) of the 1.5 m behind it,
    away from the road, which the drive saw past the car at grazing angles only. Objects
    behind a car stay: the accumulated scans see them from the positions before and after."""
    hidden = np.zeros(len(xyz), dtype=bool)
    if not len(cars):
        return hidden
    tree = cKDTree(xyz[:, :2])
    z = xyz[:, 2] - ground_z
    for x, y, tx, ty, nx, ny in cars:
        near = np.asarray(tree.query_ball_point([x, y], 4.0), dtype=np.int64)
        if not len(near):
            continue
        d = xyz[near, :2] - [x, y]
        along, across = d @ [tx, ty], d @ [nx, ny]
        under = (np.abs(along) < 2.3) & (np.abs(across) < 0.95) & (z[near] < 1.6)
        behind = (np.abs(along) < 2.0) & (across >= 0.95) & (across < 2.45) & (z[near] < 0.3)
        hidden[near[under | behind]] = True
    return hidden


# The solid structures a scanner cannot see through. Vegetation, fences and guard rails
# let part of the laser through and are not occluders; parked cars are ``hidden_by_cars``.
OCCLUDER_CLASSES = ("building", "garage", "wall")


def hidden_from_route(
    xyz: np.ndarray,
    occluders: np.ndarray,
    route: np.ndarray,
    conf: SynthConfig,
    sensor_height_m: float = 1.7,
    sensor_step_m: float = 3.0,
) -> np.ndarray:
    """Points no scanner position on ``route`` has in its line of sight (bool, N).

    ``occluders`` (M, 3): the surface points of solid structures (``OCCLUDER_CLASSES``), all
    of them, not only the scanned ones. They are gridded at 0.25 m (the highest point of each
    grid cell). From each scanner position (every ``sensor_step_m`` of the route,
    ``sensor_height_m`` above the ground, up to ``scan_range_m``), a point is hidden when an
    occluder at least 0.5 m nearer, in the same 0.5 degree of azimuth, rises above the line
    from the scanner to the point. A point is kept when one position sees it: the accumulated
    scans see past a corner from further along the street.
    """
    hidden = np.ones(len(xyz), dtype=bool)
    if not len(xyz):
        return hidden
    reach = conf.scan_range_m
    cell, d_angle, d_range = 0.25, np.deg2rad(0.5), 0.5
    n_angle, n_range = int(round(2 * np.pi / d_angle)), int(np.ceil(reach / d_range)) + 1
    if len(occluders):
        keys = np.floor(occluders[:, :2] / cell).astype(np.int64)
        keys, inverse = np.unique(keys, axis=0, return_inverse=True)
        top = np.full(len(keys), -np.inf)
        np.maximum.at(top, inverse.ravel(), occluders[:, 2])
        occ_xy, occ_top = (keys + 0.5) * cell, top
    else:
        occ_xy, occ_top = np.zeros((0, 2)), np.zeros(0)
    occ_tree = cKDTree(occ_xy) if len(occ_xy) else None
    point_tree = cKDTree(xyz[:, :2])
    # Scanner positions every sensor_step_m, a route driven twice counted once.
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(route, axis=0), axis=1))])
    at = np.searchsorted(arc, np.arange(0.0, arc[-1] + 1e-9, sensor_step_m))
    sensors = route[np.minimum(at, len(route) - 1)]
    _, first = np.unique(np.round(sensors / sensor_step_m), axis=0, return_index=True)
    sensors = sensors[np.sort(first)]
    span = int(np.ceil(np.arctan(cell) / d_angle)) + 1  # bins an occluder covers at 1 m
    for s in sensors:
        near = np.asarray(point_tree.query_ball_point(s, reach), dtype=np.int64)
        near = near[hidden[near]]
        if not len(near):
            continue
        horizon = np.full((n_angle, n_range), -np.inf)
        if occ_tree is not None:
            occ = np.asarray(occ_tree.query_ball_point(s, reach), dtype=np.int64)
            d = occ_xy[occ] - s
            r = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1.0)
            slope = (occ_top[occ] - sensor_height_m) / r
            angle = np.arctan2(d[:, 1], d[:, 0])
            half = np.arctan(cell * 0.71 / r)  # the grid cell's angular half-width
            low = np.floor((angle - half) / d_angle).astype(np.int64)
            high = np.floor((angle + half) / d_angle).astype(np.int64)
            ring = np.minimum((r / d_range).astype(np.int64), n_range - 1)
            for j in range(span):
                on = low + j <= high
                np.maximum.at(horizon, ((low[on] + j) % n_angle, ring[on]), slope[on])
            horizon = np.maximum.accumulate(horizon, axis=1)
        d = xyz[near, :2] - s
        r = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-6)
        slope = (xyz[near, 2] - sensor_height_m) / r
        bins = np.floor(np.arctan2(d[:, 1], d[:, 0]) / d_angle).astype(np.int64) % n_angle
        ring = (r / d_range).astype(np.int64) - 2  # occluders at least 0.5 m nearer
        blocked = np.zeros(len(near), dtype=bool)
        inner = ring >= 0
        blocked[inner] = horizon[bins[inner], ring[inner]] > slope[inner]
        hidden[near[~blocked]] = False
    return hidden


def sun_direction(rng: np.random.Generator) -> tuple[float, float]:
    """The sun of one drive: azimuth (radians, counter-clockwise from +x) and elevation.
    KITTI-360 was recorded on 2013-05-28 in Karlsruhe (49 N), in daylight: the sun stood
    between 25 and 60 degrees high, from the east through the south to the west."""
    azimuth = np.deg2rad(90.0 - rng.uniform(70.0, 290.0))  # compass bearing to x-y angle
    return float(azimuth), float(np.deg2rad(rng.uniform(25.0, 60.0)))


def in_shadow(
    xyz: np.ndarray,
    casters: np.ndarray,
    building: np.ndarray,
    sun: tuple[float, float],
    cell: float = 0.5,
) -> np.ndarray:
    """Points the sun does not reach (bool, N), on a height grid of every surface.

    ``casters`` (M, 3): every surface point above the ground; ``building`` (M,) bool: those
    of buildings, whose footprints (the cells their walls enclose) are solid up to their
    walls' height, as a real house is. A point is in shadow when, marching towards the sun
    from 1 m away, the grid rises above the ray.
    """
    shadow = np.zeros(len(xyz), dtype=bool)
    if not len(xyz) or not len(casters):
        return shadow
    origin = np.minimum(xyz[:, :2].min(0), casters[:, :2].min(0)) - 2 * cell
    keys = np.floor((casters[:, :2] - origin) / cell).astype(np.int64)
    shape = tuple(keys.max(0) + 2)
    height = np.zeros(shape)
    np.maximum.at(height, (keys[:, 0], keys[:, 1]), casters[:, 2])
    walls = np.zeros(shape, dtype=bool)
    walls[keys[building, 0], keys[building, 1]] = True
    interior = ndimage.binary_fill_holes(walls) & ~walls
    regions, count = ndimage.label(interior)
    if count:
        ring = ndimage.grey_dilation(regions, size=3)  # each interior and its walls
        wall_height = np.where(walls, height, 0.0)
        tops = ndimage.maximum(wall_height, labels=ring, index=np.arange(1, count + 1))
        height[interior] = np.asarray(tops)[regions[interior] - 1]
    top = height.max()
    azimuth, elevation = sun
    step = np.array([np.cos(azimuth), np.sin(azimuth)]) * cell
    rise = np.tan(elevation) * cell
    active = np.flatnonzero(xyz[:, 2] < top)
    k = 2  # from 1 m away: a surface does not shade itself
    while len(active):
        at = np.floor((xyz[active, :2] + k * step - origin) / cell).astype(np.int64)
        inside = (at >= 0).all(1) & (at[:, 0] < shape[0]) & (at[:, 1] < shape[1])
        ray = xyz[active, 2] + k * rise
        hit = np.zeros(len(active), dtype=bool)
        hit[inside] = height[at[inside, 0], at[inside, 1]] > ray[inside]
        shadow[active[hit]] = True
        active = active[~hit & (ray < top)]
        k += 1
    return shadow


def box_labels(
    xyz: np.ndarray, semantic: np.ndarray, instance: np.ndarray, margin: float
) -> tuple[np.ndarray, np.ndarray]:
    """Labels as rough box primitives give them: for each object of ``SMALL_INSTANCE_CLASSES``, the
    stuff points (ground, vegetation, walls...) inside its box take its semantic and
    instance. The box is the object's points' oriented bounding box in the ground plane
    (along their principal axes) and in height, grown by ``margin`` on every side. Points
    of other instances keep theirs; where boxes overlap, the later instance id wins.
    Returns new (semantic, instance) arrays; the inputs are not changed."""
    semantic, instance = semantic.copy(), instance.copy()
    boxed = np.isin(semantic, [LABEL_IDS[name] for name in SMALL_INSTANCE_CLASSES])
    ids = np.unique(instance[boxed])
    if not len(ids):
        return semantic, instance
    stuff_index = np.flatnonzero(np.isin(semantic, [LABEL_IDS[name] for name in STUFF_CLASSES]))
    tree = cKDTree(xyz[stuff_index, :2])
    order = np.argsort(instance, kind="stable")
    starts = np.searchsorted(instance[order], ids)
    stops = np.searchsorted(instance[order], ids, side="right")
    for object_id, start, stop in zip(ids, starts, stops):
        own = xyz[order[start:stop]]
        center = own[:, :2].mean(0)
        d = own[:, :2] - center
        _, axes = np.linalg.eigh(d.T @ d)
        along = d @ axes
        low, high = along.min(0) - margin, along.max(0) + margin
        radius = float(np.linalg.norm(np.maximum(np.abs(low), np.abs(high))))
        near = stuff_index[tree.query_ball_point(center, radius)]
        if not len(near):
            continue
        local = (xyz[near, :2] - center) @ axes
        z = xyz[near, 2]
        inside = (
            (local >= low).all(1)
            & (local <= high).all(1)
            & (z >= own[:, 2].min() - margin)
            & (z <= own[:, 2].max() + margin)
        )
        semantic[near[inside]] = object_id // 1000
        instance[near[inside]] = object_id
    return semantic, instance


def _boundary(points: PointSet, rng, sub, offset, style: Style, density) -> None:
    if style.hedge:
        hedge = np.concatenate(
            [
                _offset_wall(rng, sub, offset, 0.0, 1.3, density * 1.5),
                _strip(
                    rng,
                    sub,
                    offset,
                    offset + np.sign(offset) * 0.8,
                    density * 1.5,
                    z=1.3,
                    z_noise=0.08,
                ),
            ]
        )
        points.add(hedge, "vegetation", None, False)
    else:
        pts = _offset_wall(rng, sub, offset, 0.0, 1.2, density * 1.2)
        points.add(pts, "fence", None, False)


def _offset_wall(rng, line, offset, z0, z1, density) -> np.ndarray:
    pos, _ = _along(line, np.arange(0.0, _line_length(line) + 1e-6, 1.0), offset)
    if len(pos) < 2:
        return np.zeros((0, 3))
    return np.concatenate([_wall(rng, p, q, z0, z1, density) for p, q in zip(pos[:-1], pos[1:])])


def _sub_line(line: np.ndarray, s0: float, s1: float) -> np.ndarray:
    s = np.linspace(s0, s1, max(int(s1 - s0) + 1, 2))
    return _along(line, s, 0.0)[0]


def build_junctions(points: PointSet, rng, streets: Streets, nodes: np.ndarray, density) -> None:
    """Traffic lights at busy junctions (degree >= 3) and signs at the others."""
    degree = np.bincount(streets.edges.ravel(), minlength=len(streets.nodes))
    for node in nodes:
        center = streets.nodes[node]
        if degree[node] >= 3 and rng.random() < 0.6:
            for k in range(rng.integers(2, 5)):
                angle = k * np.pi / 2 + np.pi / 4 + rng.normal(0, 0.1)
                p = center + 7.5 * np.array([np.cos(angle), np.sin(angle)])
                post = _cylinder(rng, p, 0.1, 0.0, 3.5, density * 8)
                head = _box(
                    rng,
                    p,
                    np.array([np.cos(angle), np.sin(angle)]),
                    (0.3, 0.35, 1.0),
                    3.3,
                    density * 8,
                )
                points.add(np.concatenate([post, head]), "traffic light", None, True)
        else:
            angle = rng.uniform(0, 2 * np.pi)
            p = center + 7.0 * np.array([np.cos(angle), np.sin(angle)])
            sign = _furniture(
                rng, "traffic sign", p, np.array([np.cos(angle), np.sin(angle)]), density
            )
            points.add(sign, "traffic sign", None, True)


def scan(
    xyz: np.ndarray, route: np.ndarray, rng: np.random.Generator, conf: SynthConfig
) -> np.ndarray:
    """Which points a mobile scanner keeps: the closer to the route, the more likely."""
    dist, _ = cKDTree(route).query(xyz[:, :2], distance_upper_bound=conf.scan_range_m)
    keep_prob = 1.0 / (1.0 + (dist / conf.density_falloff_m) ** 2)
    return rng.random(len(xyz)) < keep_prob  # inf distance gives probability 0
