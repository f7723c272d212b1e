"""Street networks and the trajectory a mapping vehicle drives through them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from text2pos.config import SynthConfig


@dataclass
class Streets:
    """A street graph: ``nodes`` (N, 2) junctions; ``edges`` (E, 2) node pairs;
    ``polylines[e]`` (M_e, 2) the centre line of edge e from its first to its second node,
    sampled about every metre (straight or curved)."""

    nodes: np.ndarray
    edges: np.ndarray
    polylines: list[np.ndarray]


def _polyline(a: np.ndarray, b: np.ndarray, bulge: float) -> np.ndarray:
    """A quadratic Bezier from a to b whose middle is pushed sideways by ``bulge`` metres."""
    length = float(np.linalg.norm(b - a))
    normal = np.array([-(b - a)[1], (b - a)[0]]) / max(length, 1e-9)
    control = (a + b) / 2 + 2 * bulge * normal
    t = np.linspace(0.0, 1.0, max(int(np.ceil(length)) + 1, 2))[:, None]
    return (1 - t) ** 2 * a + 2 * (1 - t) * t * control + t**2 * b


def street_network(rng: np.random.Generator, extent_m: float, conf: SynthConfig) -> Streets:
    """A jittered grid with blocks of varied size, a share of curved streets, and some
    streets removed (without disconnecting the graph) so that blocks merge irregularly."""
    axes = []
    for _ in range(2):
        gaps = rng.uniform(conf.block_min_m, conf.block_max_m, size=int(extent_m / 40) + 2)
        ticks = np.concatenate([[0.0], np.cumsum(gaps)])
        axes.append(ticks[ticks <= extent_m])
    nx, ny = len(axes[0]), len(axes[1])
    gx, gy = np.meshgrid(axes[0], axes[1], indexing="ij")
    nodes = np.stack([gx.ravel(), gy.ravel()], axis=1)
    nodes += rng.normal(0.0, 0.08 * conf.block_min_m, size=nodes.shape)
    index = np.arange(nx * ny).reshape(nx, ny)
    edges = np.concatenate(
        [
            np.stack([index[:-1, :].ravel(), index[1:, :].ravel()], axis=1),
            np.stack([index[:, :-1].ravel(), index[:, 1:].ravel()], axis=1),
        ]
    )
    # Remove ~20% of the streets where the graph stays connected.
    keep = np.ones(len(edges), dtype=bool)
    for e in rng.permutation(len(edges))[: int(0.2 * len(edges))]:
        keep[e] = False
        kept = edges[keep]
        graph = coo_matrix((np.ones(len(kept)), (kept[:, 0], kept[:, 1])), shape=(len(nodes),) * 2)
        if connected_components(graph, directed=False)[0] > 1:
            keep[e] = True
    edges = edges[keep]
    curved = rng.random(len(edges)) < conf.curved_share
    bulges = np.where(curved, rng.uniform(-conf.curvature_m, conf.curvature_m, len(edges)), 0.0)
    polylines = [_polyline(nodes[i], nodes[j], b) for (i, j), b in zip(edges, bulges)]
    return Streets(nodes=nodes, edges=edges, polylines=polylines)


def drive(
    rng: np.random.Generator, streets: Streets, length_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Drive through the network for ``length_m`` metres.

    The driver prefers streets not yet driven and keeps going roughly straight, so the route
    covers a district like a mapping campaign does, with occasional revisits.
    Returns the route's positions (F, 2), one every ~1 m, and the ids of the driven edges.
    """
    adjacency: dict[int, list[int]] = {}
    for e, (i, j) in enumerate(streets.edges):
        adjacency.setdefault(int(i), []).append(e)
        adjacency.setdefault(int(j), []).append(e)
    center = streets.nodes.mean(0)
    node = int(np.argmin(np.linalg.norm(streets.nodes - center, axis=1)))
    visits = np.zeros(len(streets.edges), dtype=int)
    heading = rng.normal(size=2)
    pieces, driven, total = [], [], 0.0
    while total < length_m:
        options = adjacency[node]
        scores = []
        for e in options:
            a, b = streets.edges[e]
            other = b if a == node else a
            direction = streets.nodes[other] - streets.nodes[node]
            direction /= np.linalg.norm(direction) + 1e-9
            straight = float(direction @ heading) / (np.linalg.norm(heading) + 1e-9)
            scores.append(1.5 * straight - 2.0 * visits[e] + rng.gumbel())
        e = options[int(np.argmax(scores))]
        a, b = streets.edges[e]
        line = streets.polylines[e] if a == node else streets.polylines[e][::-1]
        node = int(b if a == node else a)
        heading = line[-1] - line[0]
        visits[e] += 1
        driven.append(e)
        pieces.append(line[:-1])
        total += float(np.linalg.norm(np.diff(line, axis=0), axis=1).sum())
    route = np.concatenate(pieces)
    # Resample at 1 m spacing by arc length.
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(route, axis=0), axis=1))])
    s = np.arange(0.0, arc[-1], 1.0)
    positions = np.stack([np.interp(s, arc, route[:, 0]), np.interp(s, arc, route[:, 1])], axis=1)
    return positions, np.unique(driven)


def poses_from_route(positions: np.ndarray, height_m: float = 1.7) -> np.ndarray:
    """(F, 3, 4) vehicle-to-world matrices: yaw along the route, translation at the vehicle."""
    tangent = np.gradient(positions, axis=0)
    yaw = np.arctan2(tangent[:, 1], tangent[:, 0])
    c, s = np.cos(yaw), np.sin(yaw)
    poses = np.zeros((len(positions), 3, 4))
    poses[:, 0, 0], poses[:, 0, 1], poses[:, 1, 0], poses[:, 1, 1] = c, -s, s, c
    poses[:, 2, 2] = 1.0
    poses[:, :2, 3] = positions
    poses[:, 2, 3] = height_m
    return poses
