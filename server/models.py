"""Pydantic models of the REST responses (the OpenAPI schema at /docs; see server/API.md).

The hot endpoints encode their JSON with orjson directly (numpy arrays, no per-float
validation); these models document the shapes, and the tests validate real responses
against them.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

Status = Literal["solved", "failed", "infeasible", "timeout"]
CellStatus = Literal["solved", "failed", "infeasible", "timeout", "missing"]


class ErrorOut(BaseModel):
    detail: str = Field(description="What was wrong and what is valid")
    field: str | None = Field(None, description="The offending parameter, when one is to blame")


class HealthOut(BaseModel):
    status: Literal["ok"]
    library: str = Field(description="File name of the library served")
    n_gaits: int
    generation: int = Field(description="Increases by one each time a replaced file is loaded")
    loaded_at: str
    created: str
    reload_error: str | None = Field(description="Why the file on disk was not loaded, if it changed and is unusable")
    viewer_url: str | None


class AxisOut(BaseModel):
    name: str
    values: list[float]
    unit: str | None = Field(description="The axis's unit (from the family registry; null for an axis it does not know)")


class CellOut(BaseModel):
    index: list[int]
    grid: dict[str, float]
    status: CellStatus
    gait_id: str | None
    reason: str
    walked: bool | None = Field(description="It walked in its closed-loop simulation; false: it fell; null: not simulated")
    usable: bool = Field(description="Solved (its check passed) and walked")
    sim_reason: str = Field(description="Why it fell (\"\" unless walked is false)")


class WalkCountsOut(BaseModel):
    """Of the solved gaits: how many walked, fell, were never simulated; usable = walked."""

    walked: int
    fell: int
    not_simulated: int
    usable: int


class FamilyOut(BaseModel):
    axes: list[AxisOut]
    counts: dict[str, int]
    walks: WalkCountsOut
    total: int
    cells: list[CellOut]
    off_grid: list[str]
    certificates: list[dict[str, Any]] | None = Field(
        description="Each cell's certificate (kind cell: cell, passed, failures, checks, walked, walk_reason); "
                    "null when the library is not certified")


class LibraryOut(BaseModel):
    library: str
    created: str
    generator_version: str
    git_commit: str
    git_dirty: str
    robot_urdf_sha256: str
    n_gaits: int
    counts: dict[str, int]
    walks: WalkCountsOut
    families: dict[str, FamilyOut]


class GaitRow(BaseModel):
    gait_id: str
    family: str
    grid: dict[str, float]
    status: Status
    reason: str
    warm_start: str
    solve_time_s: float | None
    iterations: int | None
    cost: float | None
    peak_torque_nm: float | None
    max_dynamics_residual: float | None
    duration_s: float | None
    speed_mps: float | None
    sim_success: bool | None
    sim_reason: str | None
    walked: bool | None = Field(description="It walked in its closed-loop simulation; false: it fell; null: not simulated")
    usable: bool = Field(description="Solved (its check passed) and walked")


class GaitListOut(BaseModel):
    total: int = Field(description="Rows matching the filters (before limit/offset)")
    gaits: list[GaitRow]


class TrajectoryOut(BaseModel):
    """Rows in time: t (N,), q v vdot (N, nq), u (N, nu), forces (N, 4, 2)."""

    t: list[float]
    q: list[list[float]]
    v: list[list[float]]
    vdot: list[list[float]]
    u: list[list[float]]
    forces: list[list[list[float]]]


class KnotsOut(TrajectoryOut):
    mode: list[int]
    virtual: list[bool]


class SamplesOut(TrajectoryOut):
    rate_hz: float


class GaitOut(GaitRow):
    model_config = ConfigDict(extra="allow")

    spec: dict
    solver: dict
    check: dict
    simulation: dict | None
    slacks: dict
    q_names: list[str]
    u_names: list[str]
    contact_names: list[str]
    force_components: list[str]
    stance: list[str]
    stride: list[float] | None
    footholds: list[list[float]] | None
    knots: KnotsOut | None
    samples: SamplesOut | None


class SourceOut(BaseModel):
    gait_id: str
    weight: float


class UncertifiedOut(BaseModel):
    gait_id: str
    reason: str = Field(description="Why the corner is not usable: 'fell: ...' or 'not simulated'")


class QueryOut(TrajectoryOut):
    family: str
    point: dict[str, float]
    rate_hz: float
    duration_s: float
    speed_mps: float
    stride: list[float]
    exact: bool
    sources: list[SourceOut]
    uncertified: list[UncertifiedOut] = Field(
        description="Corners used that did not walk (only with allow_uncertified=true; else the query is a 409)")
    q_names: list[str]
    u_names: list[str]
    contact_names: list[str]
    certificate: dict[str, Any] | None = Field(
        description="The answer's certificate: kind (gait: a grid point, judged by its gait; answer: the worse "
                    "of the cells it lies in or on), passed, failures, cells (library/SCHEMA.md, Cell certificates); "
                    "a failed one is a 409 unless allow_uncertified=true")
    method: str = Field(description="How the answer was made: samples, restored, mode-aligned, global-phase "
                        "or polished")
    stance: list[str] = Field(description="Stance side of each mode")
    touchdowns: list[float] = Field(description="The start time of every mode after the first, s")
    mode: list[int] = Field(description="Mode of each sample (post-impact at a touchdown)")
    footholds: list[list[float]] | None = Field(description="Stance-foot centre (x, z) of each mode, m")
    check: dict[str, Any] | None = Field(
        description="With check=true: the independent dense check of the answer at its exact point (passed, "
                    "failures, samples, figures: each the worst value, its time and which point or joint)")
    polish: dict[str, Any] | None = Field(
        description="With polish=true: how the polished gait was solved (status, warm_start, attempts, wall_s, "
                    "the check's figures)")


class ViewerOut(BaseModel):
    url: str | None


class PlanLegOut(BaseModel):
    """One piece of a route: a leg (its steady walking) or the transition between two legs."""

    model_config = ConfigDict(extra="allow")

    piece: int
    kind: Literal["leg", "transition"]
    leg: int = Field(description="The leg's index (a transition: the leg it leaves)")
    text: str
    gait_id: str | None = Field(description="The grid point's gait or the transition (null: a leg between grid points)")
    method: str = Field(description="restored (a grid point's gait), mode-aligned (a blend) or transition")
    t0: float = Field(description="Where the piece starts in the route, s")
    t1: float
    span: list[float] = Field(description="The piece's own times it walks [from, to], s (a leg's run past one stride)")
    shift: list[float] = Field(description="(dx, dz) m its base was moved by")
    certificate: dict[str, Any] | None = Field(description="A leg's certificate (as /api/query's); null for a transition")


class PlanEventOut(BaseModel):
    t: float = Field(description="The touchdown instant, s")
    mode: int = Field(description="The mode it starts")
    stance: str = Field(description="The side that lands (the new stance)")
    foothold: list[float] = Field(description="Its foothold (x, z), m")


class JunctionOut(BaseModel):
    t: float
    kind: Literal["piece", "stride"] = Field(description="piece: a seam between two pieces; stride: a stride boundary "
                                                         "inside a leg")
    pieces: list[int]
    dq_max: float = Field(description="The largest jump of q across it (m or rad)")
    dq_name: str
    dv_max: float = Field(description="The largest jump of v across it (m/s or rad/s): not a touchdown, so near 0")
    dv_name: str
    dfoothold_m: float


class PlanOut(TrajectoryOut):
    route: str = Field(description="The route as read (legs separated by ';')")
    rate_hz: float
    duration_s: float
    samples: int
    distance_m: float
    q_names: list[str]
    u_names: list[str]
    contact_names: list[str]
    stance: list[str] = Field(description="Stance side of each mode, along the whole route")
    touchdowns: list[float] = Field(description="The start time of every mode after the first, s")
    mode: list[int] = Field(description="Mode of each sample (post-impact at a touchdown)")
    footholds: list[list[float]] = Field(description="Stance-foot centre (x, z) of each mode, m")
    legs: list[PlanLegOut] = Field(description="The pieces in order: legs and the transitions between them")
    events: list[PlanEventOut] = Field(description="Every touchdown")
    junctions: list[JunctionOut] = Field(description="Every seam and stride boundary with its jumps of q and v")
    max_dq: float
    max_dv: float
    terrain: list[dict[str, Any]] = Field(
        description="Each piece's terrain (its spec dict) moved by (dx, dz), for x from x0 to x1 (null: unbounded)")
    certified: bool = Field(description="Every piece usable and every leg's certificate passed")
    uncertified: list[UncertifiedOut] = Field(
        description="Corners and transitions used that did not walk (only with allow_uncertified=true)")
