"""The viewer's web application (FastAPI): the page, and the JSON and PNG endpoints it calls.

``GET /`` the page (``static/index.html``); ``GET /api/summary`` the filter choices, the label
kinds, the model and the exclusion list; ``GET /api/statistics`` the
:mod:`pipeline.stats` figures; ``GET /api/actions`` a page of actions (``view=episodes``: of
episodes) under the filters of :class:`~pipeline.viewer.dataset.Filters`;
``GET /api/rows/{index}/{column}.png`` an image of a row (``overlay=true``: with its executed
action drawn); ``GET /api/rows/{index}/heatmap.png`` the model's heatmap over the image before;
``GET /api/plots/grasp_rate.png`` the grasp rate over the collection; ``POST /api/exclusions``
and ``DELETE /api/exclusions/{episode_index}`` mark and unmark an episode. A bad request gets
400 with its reason, an unknown row 404.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
from fastapi import FastAPI, HTTPException, Query
from fastapi.responses import FileResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, Field

from pipeline.artifacts import ArtifactError
from pipeline.exclusions import ExclusionError
from pipeline.geometry import OrthographicCamera
from pipeline.inference.plan import ControllerError
from pipeline.reports.common import plt
from pipeline.schema import IMAGE_COLUMNS, camera_of, decode_depth_png
from pipeline.viewer.dataset import MAX_PAGE, Filters, ViewerDataset, ViewerError
from pipeline.viewer.heatmaps import ModelHeatmaps
from pipeline.viewer.images import color_image, draw_action, draw_heatmap, height_image, png

STATIC = Path(__file__).parent / "static"
DEPTH_COLUMNS = ("depth_before", "depth_after", "object_depth", "goal_depth")
OVERLAY_COLUMNS = ("depth_before", "color_before", "depth_after", "color_after")
"""The images of the scene the action was taken in: the executed action can be drawn on them."""


class ExclusionRequest(BaseModel):
    episode_index: int = Field(ge=0)
    reason: str = Field(default="", max_length=500)


def _json_safe(row: dict) -> dict:
    """A row for JSON: NaN and infinities as null."""
    return {k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in row.items()}


def _png_response(data: bytes) -> Response:
    return Response(data, media_type="image/png", headers={"Cache-Control": "no-store"})


def create_app(dataset: ViewerDataset, heatmaps: ModelHeatmaps | None = None) -> FastAPI:
    """The viewer of ``dataset``, with ``heatmaps`` of a model if given."""
    app = FastAPI(title="pipeline dataset viewer", version="1")
    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    def bad(error: Exception) -> HTTPException:
        missing = isinstance(error, ViewerError) and str(error).startswith("no row")
        return HTTPException(404 if missing else 400, str(error))

    @app.get("/", include_in_schema=False)
    def page() -> FileResponse:
        return FileResponse(STATIC / "index.html")

    @app.get("/api/summary")
    def summary() -> dict:
        exclusions = dataset.exclusions()
        return {
            "dataset": str(dataset.path),
            "files": [f.name for f in dataset.files()],
            "rows": dataset.scan().select("index").collect().height,
            "choices": dataset.choices(),
            "labels": [{"kind": s.kind, "column": s.column} for s in dataset.labels],
            "model": None if heatmaps is None else {"model_id": heatmaps.model_id},
            "exclusions_file": None
            if dataset.exclusions_path is None
            else str(dataset.exclusions_path),
            "excluded_episodes": [e.episode_index for e in exclusions.episodes],
            "max_page": MAX_PAGE,
        }

    @app.get("/api/statistics")
    def statistics() -> dict:
        return dataset.statistics()

    @app.get("/api/actions")
    def actions(
        view: str = Query("actions", pattern="^(actions|episodes)$"),
        primitive: str | None = None,
        policy: str | None = None,
        round: int | None = None,
        object_set: str | None = None,
        reward_min: float | None = None,
        reward_max: float | None = None,
        label_min: float | None = None,
        label_max: float | None = None,
        episode_index: int | None = None,
        offset: int = 0,
        limit: int = 24,
    ) -> dict:
        filters = Filters(
            primitive or None,
            policy or None,
            round,
            object_set or None,
            reward_min,
            reward_max,
            label_min,
            label_max,
            episode_index,
        )
        query = dataset.episodes if view == "episodes" else dataset.actions
        try:
            total, rows = query(filters, offset, limit)
        except ViewerError as error:
            raise bad(error) from error
        return {"total": total, "offset": offset, "rows": [_json_safe(r) for r in rows]}

    @app.get("/api/rows/{index}/heatmap.png")
    def heatmap(index: int) -> Response:
        if heatmaps is None:
            raise HTTPException(404, "the viewer was started without a model (--model)")
        try:
            row = dataset.row(index, ["depth_before", "color_before"])
            heat = heatmaps.of_row(row)
        except (ViewerError, ArtifactError, ControllerError, ValueError) as error:
            raise bad(error) from error
        camera = camera_of(row)
        image = height_image(row["depth_before"], camera)
        image = draw_heatmap(image, heat, camera, heatmaps.pixel_size_m)
        return _png_response(png(draw_action(image, camera, row)))

    @app.get("/api/rows/{index}/{column}.png")
    def image(index: int, column: str, overlay: bool = False) -> Response:
        if column not in IMAGE_COLUMNS:
            raise HTTPException(400, f"not an image column: {column!r}")
        try:
            row = dataset.row(index, [column])
        except ViewerError as error:
            raise bad(error) from error
        data = row[column]
        if data is None:
            raise HTTPException(404, f"row {index} has no {column}")
        camera = camera_of(row)
        if column == "object_depth":  # at its own resolution
            picture = height_image(data, _object_camera(row, data))
        elif column in DEPTH_COLUMNS:
            picture = height_image(data, camera)
        else:
            picture = color_image(data)
        if overlay and column in OVERLAY_COLUMNS:
            picture = draw_action(picture, camera, row)
        return _png_response(png(picture))

    @app.get("/api/plots/grasp_rate.png")
    def grasp_rate() -> Response:
        return _png_response(grasp_rate_plot(dataset))

    @app.post("/api/exclusions")
    def exclude(request: ExclusionRequest) -> dict:
        return _set_excluded(dataset, request.episode_index, True, request.reason)

    @app.delete("/api/exclusions/{episode_index}")
    def include(episode_index: int) -> dict:
        return _set_excluded(dataset, episode_index, False)

    return app


def _object_camera(row: dict, data: bytes) -> OrthographicCamera:
    """The object image's camera: its own pixel count and pixel size, the scene's height."""
    h, w = decode_depth_png(data).shape
    return OrthographicCamera(w, h, float(row["object_pixel_size_m"]), row["camera_height_m"])


def _set_excluded(dataset: ViewerDataset, episode: int, excluded: bool, reason: str = "") -> dict:
    try:
        exclusions = dataset.set_excluded(episode, excluded, reason)
    except ExclusionError as error:
        raise HTTPException(400, str(error)) from error
    return {"excluded_episodes": [e.episode_index for e in exclusions.episodes]}


def grasp_rate_plot(dataset: ViewerDataset) -> bytes:
    """PNG: the grasp rate over the grasps in collection order (a moving average over about a
    tenth of them, at least 10), with each round's rate as a dashed step."""
    grasps = dataset.grasp_outcomes()
    fig, ax = plt.subplots(figsize=(6.4, 2.6))
    if grasps.height:
        success = grasps["grasp_success"].cast(float).to_numpy()
        window = max(10, grasps.height // 10)
        kernel = np.ones(min(window, len(success)))
        moving = np.convolve(success, kernel, "valid") / kernel.size
        ax.plot(np.arange(kernel.size, len(success) + 1), 100 * moving, label=f"last {kernel.size}")
        rounds = grasps["round"].to_numpy()
        for value in np.unique(rounds):
            at = np.flatnonzero(rounds == value)
            rate = 100 * success[at].mean()
            ax.hlines(rate, at[0] + 1, at[-1] + 1, colors="tab:orange", linestyles="--")
            ax.annotate(f"round {value}: {rate:.1f} %", (at[0] + 1, rate), fontsize=7)
        ax.legend(loc="upper left", fontsize=7)
    else:
        ax.text(0.5, 0.5, "no grasps yet", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("grasp attempt")
    ax.set_ylabel("grasp rate (%)")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    return buffer.getvalue()
