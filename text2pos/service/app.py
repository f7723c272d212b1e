"""``text2pos serve``: FastAPI app over a loaded ``Localizer``.

- ``POST /localize`` ``{"text": "...", "k": 10, "heading": null}``: the top-k answers
  (world xy, cell id and box, score, the probability of lying within 5 m and 10 m) and
  the description as read (its hints with their spans, class, colour, relation, distance
  and warnings; the words skipped). With ``"hints": [...]`` (the reading as a person
  corrected it on the page: each hint's span, text, class, colour and relation) those
  hints are localized instead of a new reading of the text;
- ``GET /labels``: the classes, colours and relations a hint may take;
- ``GET /maps``: the districts and their extents; ``GET /maps/{scene}/points``: a
  subsample of a district's points with their classes, for the page's map;
- ``GET /examples``: a few descriptions of the map to try; ``GET /health``;
- ``GET /``: the web page (all assets served by the app, nothing from the internet);
  OpenAPI docs at ``/docs``.

Bad requests get a 4xx with ``{"error": "..."}``: invalid JSON or UTF-8, wrong types, an
empty, unrecognisable or too long text, k out of range, a body over ``MAX_BODY_BYTES``.
Models and the faiss index are loaded once; localizations run one at a time on one thread
of their own, so concurrent requests never share half-updated state (the models and the
localizer's hint cache are not thread-safe) and the event loop stays free meanwhile.
"""

from __future__ import annotations

import asyncio
from concurrent.futures import ThreadPoolExecutor
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, Field
from starlette.exceptions import HTTPException as StarletteHTTPException

from text2pos.dataset import schema
from text2pos.errors import InputError
from text2pos.labels import CLASS_COLORS, CLASS_NAMES, COLOR_NAMES
from text2pos.language.reader import (
    MAX_CHARACTERS,
    OPPOSITE,
    Hint,
    Reading,
    read_description,
)
from text2pos.localize import MAX_K, Localizer

STATIC = Path(__file__).parent / "static"
MAX_BODY_BYTES = 16_384


RELATIONS = ("on-top", "north", "east", "south", "west")
MAX_HINTS = 32


class HintIn(BaseModel):
    """A hint as a person corrected it: ``relation`` None is "near it, no direction". A
    hint of a response may be sent back as it came (its ``warning`` is not used)."""

    model_config = ConfigDict(extra="forbid", strict=True, populate_by_name=True)

    span: list[int] = Field(default=[0, 0], min_length=2, max_length=2)
    text: str = Field(default="", max_length=MAX_CHARACTERS)
    class_: Literal[CLASS_NAMES[1:]] = Field(alias="class")  # type: ignore[valid-type]
    color: Literal[COLOR_NAMES] | None = None  # type: ignore[valid-type]
    relation: Literal[RELATIONS] | None = None  # type: ignore[valid-type]
    distance_m: float | None = None
    warning: str | None = None


class LocalizeRequest(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)

    text: str = Field(max_length=MAX_CHARACTERS, description="the description, in any words")
    k: int = Field(default=10, ge=1, le=MAX_K, description="answers to return")
    heading: Literal["north", "east", "south", "west"] | None = Field(
        default=None, description="the way the speaker faces, for left/right/in front/behind"
    )
    hints: list[HintIn] | None = Field(
        default=None,
        max_length=MAX_HINTS,
        description="the reading as corrected: localize these hints, not a new reading",
    )


class HintOut(BaseModel):
    span: list[int] = Field(description="characters start, end of the mention in the text")
    text: str
    class_: str = Field(alias="class")
    color: str | None
    relation: str | None = Field(description="where the position is relative to the object")
    distance_m: float | None
    warning: str | None


class SkippedOut(BaseModel):
    span: list[int]
    text: str


class AnswerOut(BaseModel):
    rank: int
    x: float
    y: float
    scene: str
    cell_id: str
    score: float
    p_within: dict[str, float] | None = Field(
        description="probability that the answer lies within d metres of the truth, per d "
        '("5", "10"); null without a calibration'
    )
    box: list[float] = Field(description="the cell: x0, y0, x1, y1 (metres)")


class LocalizeResponse(BaseModel):
    hints: list[HintOut]
    heading: str | None
    skipped: list[SkippedOut]
    warnings: list[str]
    answers: list[AnswerOut]


def _error(status: int, message: str) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status)


def _validation_message(error: RequestValidationError) -> str:
    parts = []
    for e in error.errors():
        where = ".".join(str(p) for p in e.get("loc", ()) if p != "body") or "body"
        parts.append(f"{where}: {e.get('msg', 'invalid')}")
    return "; ".join(parts) or "invalid request"


def create_app(localizer: Localizer, data: Path, max_points: int = 60_000) -> FastAPI:
    """The app over a loaded localizer and its dataset folder (for the map points)."""
    # The localization thread uses one intra-op torch thread (thread-local): with torch's
    # OpenMP pool, multi-threaded ops called from a thread other than the one that made the
    # pool ran several times slower (docs/localization.md), and the other core serves HTTP.
    worker = ThreadPoolExecutor(
        1, thread_name_prefix="text2pos-localize", initializer=torch.set_num_threads, initargs=(1,)
    )

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        yield
        worker.shutdown()

    app = FastAPI(
        title="text2pos",
        description="Where am I? Localize a description of the surroundings in a city map.",
        lifespan=lifespan,
    )
    db = localizer.database
    points_cache: dict[str, dict] = {}
    maps = []
    for s, scene in enumerate(db.scenes):
        cells = np.flatnonzero(db.cell_scene == s)
        boxes = db.cell_box(cells)
        lo, hi = boxes[:, :2].min(0), boxes[:, 2:].max(0)
        maps.append(
            {
                "scene": scene,
                "extent": [float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])],
                "num_cells": len(cells),
            }
        )
    rng = np.random.default_rng(0)
    picked = rng.choice(db.num_descriptions, min(6, db.num_descriptions), replace=False)
    templates = [" ".join(str(h) for h in db.desc_hints[d]) for d in picked]
    # half of the examples in a person's words, half in the template's
    examples = [_in_own_words(t) for t in templates[: len(templates) // 2]]
    examples += templates[len(templates) // 2 :]

    @app.middleware("http")
    async def limit_body(request: Request, call_next):
        length = request.headers.get("content-length")
        if length is not None and (not length.isdigit() or int(length) > MAX_BODY_BYTES):
            return _error(413, f"request body over {MAX_BODY_BYTES} bytes")
        return await call_next(request)

    @app.exception_handler(RequestValidationError)
    async def invalid_request(request: Request, error: RequestValidationError):
        return _error(422, _validation_message(error))

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, error: StarletteHTTPException):
        return _error(error.status_code, str(error.detail))

    @app.exception_handler(InputError)
    async def bad_input(request: Request, error: InputError):
        return _error(400, str(error))

    @app.get("/", include_in_schema=False)
    def page() -> FileResponse:
        return FileResponse(STATIC / "index.html")

    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.get("/health")
    def health() -> dict:
        return {"status": "ok", "cells": localizer.num_cells, "scenes": len(db.scenes)}

    @app.get("/maps")
    def list_maps() -> dict:
        return {"maps": maps}

    @app.get("/maps/{scene}/points")
    def map_points(scene: str) -> dict:
        if scene not in db.scenes:
            return _error(404, f"no map {scene!r}; see /maps")
        if scene not in points_cache:
            points_cache[scene] = _points(data, scene, max_points)
        return points_cache[scene]

    @app.get("/examples")
    def list_examples() -> dict:
        return {"examples": examples}

    @app.get("/labels")
    def labels() -> dict:
        return {"classes": CLASS_NAMES[1:], "colors": COLOR_NAMES, "relations": RELATIONS}

    @app.post("/localize", response_model=LocalizeResponse)
    async def localize(request: LocalizeRequest) -> LocalizeResponse:
        if request.hints is None:
            reading = read_description(request.text, request.heading)  # refused before queueing
        else:
            reading = corrected_reading(request)
        if request.k > localizer.num_cells:
            raise InputError(f"k: {request.k} is more than the {localizer.num_cells} cells")
        result = await asyncio.get_running_loop().run_in_executor(
            worker, localizer.answer, reading, request.k
        )
        out = []
        for a in result:
            box = [float(v) for v in db.cell_box(a.cell_index)]
            out.append(
                AnswerOut(
                    rank=a.rank,
                    x=a.x,
                    y=a.y,
                    scene=a.scene,
                    cell_id=a.cell_id,
                    score=a.score,
                    p_within=a.p_within,
                    box=[float(v) for v in box],
                )
            )
        read = result.to_dict()
        return LocalizeResponse(
            hints=[HintOut(**h) for h in read["hints"]],
            heading=read["heading"],
            skipped=[SkippedOut(**w) for w in read["skipped"]],
            warnings=read["warnings"],
            answers=out,
        )

    return app


def corrected_reading(request: LocalizeRequest) -> Reading:
    """The reading a person corrected on the page: their hints, as given."""
    if not request.hints:
        raise InputError("hints: every hint was dropped; keep at least one, or send none")
    hints = [
        Hint(
            start=h.span[0],
            end=h.span[1],
            text=h.text,
            class_name=h.class_,
            color=h.color,
            relation=h.relation,
            distance_m=h.distance_m,
        )
        for h in request.hints
    ]
    return Reading(request.text, hints, request.heading)


def _in_own_words(template: str) -> str:
    """A template description as a person might say it, for the page's examples."""
    parts = []
    for hint in read_description(template).hints:
        thing = f"{hint.color} {hint.class_name}" if hint.color else hint.class_name
        if hint.relation == "on-top":
            parts.append(f"I'm standing on the {thing}.")
        elif hint.relation:
            parts.append(f"There's a {thing} to my {OPPOSITE[hint.relation]}.")
        else:
            parts.append(f"I'm near a {thing}.")
    return " ".join(parts)


def _points(data: Path, scene: str, max_points: int) -> dict:
    """A seeded subsample of the district's object points: x, y (decimetres, as integers
    to keep the JSON small) and class index, with the class names and colours."""
    objects = schema.load_npz(schema.scene_dir(data, scene) / "objects.npz")
    xyz, offsets = objects["xyz"], objects["offsets"]
    point_class = np.repeat(objects["class_index"], np.diff(offsets))
    rng = np.random.default_rng(0)
    pick = np.sort(rng.choice(len(xyz), min(max_points, len(xyz)), replace=False))
    present = sorted({int(c) for c in np.unique(point_class[pick])})
    return {
        "scene": scene,
        "x_dm": np.round(xyz[pick, 0] * 10).astype(np.int64).tolist(),
        "y_dm": np.round(xyz[pick, 1] * 10).astype(np.int64).tolist(),
        "class_index": point_class[pick].astype(int).tolist(),
        "classes": {str(c): CLASS_NAMES[c] for c in present},
        "colors": {str(c): CLASS_COLORS.get(CLASS_NAMES[c], "#000000") for c in present},
    }
