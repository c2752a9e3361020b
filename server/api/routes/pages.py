"""The operator dashboard: server-rendered pages over the same database and rules as the API. Pages need a
signed-in user (else they redirect to the login); what a page offers follows the user's role, and every change
goes through the API, which checks the role again."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Annotated, Any
from urllib.parse import urlencode

from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from fastapi.templating import Jinja2Templates
from sqlalchemy import func, select

from server.api import metrics_view
from server.api.deps import Digits, Principal, optional_principal, services
from server.api.schemas import MAX_INT
from server.api.trial_views import failure_out, trial_out
from server.core import Knot, Position, Separation, Tightness
from server.db.models import FailureRecord, FrameRecord, LabelSet, Role, TrainingRun, Trial
from server.db.trial_queries import STATUSES, TrialFilters, modes_for, page_of_trials, scored_rows
from server.robot.lab_config import LabConfig, LabConfigError
from server.sgtm.failures import MODE_NAMES
from server.sgtm.metrics import FAILURE_MODES
from server.sgtm.policy import POLICIES
from server.sgtm.protocol import tables
from server.vision.annotation import KnotClass
from server.vision.backends import BACKENDS

DASHBOARD = Path(__file__).resolve().parents[2] / "dashboard"  # package data: a wheel ships it
PAGE_SIZE = 50

templates = Jinja2Templates(directory=DASHBOARD / "templates")
templates.env.globals["MODE_NAMES"] = MODE_NAMES
router = APIRouter(include_in_schema=False)


# Pages may be framed by this site only (the trial page frames the 3-D view)
FRAMING = {"X-Frame-Options": "SAMEORIGIN"}  # and frame-ancestors in the CSP (server/api/headers.py)
_SAFE_NEXT = re.compile(r"/(?![/\\])[\x21-\x5b\x5d-\x7e]*")  # a path on this site: no scheme, host, backslash or space


class LoginRequired(Exception):
    """A page was asked for without a signed-in user: the app answers with the login redirect."""


async def page_user(request: Request) -> Principal:
    """The signed-in user of a page; without one the request ends in the redirect to the login."""
    me = await optional_principal(request)
    if me is None:
        raise LoginRequired
    return me


PageUser = Annotated[Principal, Depends(page_user)]


async def login_redirect(request: Request, _exc: Exception | None = None) -> Response:
    """To the login, coming back here after it (an htmx refresh is told to load the whole login page)."""
    target = request.url.path + (f"?{request.url.query}" if request.url.query else "")
    login = "/login?" + urlencode({"next": target})
    if request.headers.get("HX-Request"):  # a background refresh: htmx sends the whole page to the login
        return Response(status_code=401, headers={"HX-Redirect": login})
    return RedirectResponse(login, status_code=303)


def _render(request: Request, name: str, me: Principal | None, status_code: int = 200, **ctx: Any) -> HTMLResponse:
    return templates.TemplateResponse(
        request,
        name,
        {
            "me": me,
            "can_operate": bool(me and me.role.allows(Role.OPERATOR)),
            "is_admin": bool(me and me.role.allows(Role.ADMIN)),
            **ctx,
        },
        status_code=status_code,
        headers={"Cache-Control": "no-store", **FRAMING},
    )


@router.get("/")
async def home(request: Request) -> Response:
    return RedirectResponse("/trials", status_code=303)


@router.get("/login")
async def login_page(request: Request, next: Annotated[str, Query(max_length=2000)] = "/trials") -> Response:
    safe_next = next if _SAFE_NEXT.fullmatch(next) else "/trials"  # never an open redirect
    return _render(request, "login.html", await optional_principal(request), next=safe_next)


@router.post("/login")
async def login_without_script(request: Request) -> Response:
    """Signing in needs the page's script; a form sent without it lands here (never as a URL with the password)."""
    return _render(
        request,
        "error.html",
        None,
        status_code=400,
        title="Sign-in needs JavaScript",
        message="The login form sends your password with JavaScript. Enable it and reload the page.",
    )


# ---------------------------------------------------------------------- trials list
class _Filters:
    """The trials list's filters from the query string; unknown values mean "any" rather than an error page."""

    def __init__(
        self,
        status: str | None,
        tier: int | None,
        policy: str | None,
        perception: str | None,
        backend: str | None,
        batch: int | None,
        page: int,
    ) -> None:
        self.status = status if status in STATUSES else None
        self.tier = tier
        self.policy = policy if policy in POLICIES else None
        self.perception = perception if perception in BACKENDS else None
        self.backend = backend if backend in ("sim", "robot") else None
        self.batch = batch
        self.page = page

    def query(self, **override: Any) -> str:
        d = {
            "status": self.status,
            "tier": self.tier,
            "policy": self.policy,
            "perception": self.perception,
            "backend": self.backend,
            "batch": self.batch,
            "page": self.page,
            **override,
        }
        return urlencode({k: v for k, v in d.items() if v is not None and not (k == "page" and v == 1)})


async def _trial_rows(s, f: _Filters) -> tuple[list, int]:
    rows, total = await page_of_trials(
        s,
        TrialFilters(f.status, f.tier, f.policy, f.perception, f.backend, f.batch),
        PAGE_SIZE,
        (f.page - 1) * PAGE_SIZE,
    )
    modes = await modes_for(s, [t.id for t in rows])
    return [trial_out(t, modes[t.id]) for t in rows], total


def _tier(value: str | None) -> int | None:
    """A tier filter from a form: empty (any) or 0, 1, 2; anything else is ignored."""
    return int(value) if value in ("0", "1", "2") else None


@router.get("/trials")
async def trials_page(
    request: Request,
    me: PageUser,
    status: str | None = None,
    tier: Annotated[str | None, Query(max_length=8)] = None,
    policy: str | None = None,
    perception: str | None = None,
    backend: str | None = None,
    batch: Annotated[int | None, Digits, Query(ge=1, le=MAX_INT)] = None,  # from a batch's link
    page: Annotated[int, Digits, Query(ge=1, le=MAX_INT // PAGE_SIZE)] = 1,
) -> Response:
    f = _Filters(status or None, _tier(tier), policy or None, perception or None, backend or None, batch, page)
    async with services(request).sm() as s:
        rows, total = await _trial_rows(s, f)
    name = "_trial_table.html" if request.headers.get("HX-Request") else "trials.html"
    return _render(
        request,
        name,
        me,
        trials=rows,
        total=total,
        f=f,
        pages=max(1, -(-total // PAGE_SIZE)),
        statuses=STATUSES,
        policies=sorted(POLICIES),
        backends=sorted(BACKENDS),
    )


@router.get("/trials/new")
async def launch_page(request: Request, me: PageUser) -> Response:
    if not me.role.allows(Role.OPERATOR):
        return _render(
            request,
            "error.html",
            me,
            status_code=403,
            title="Launching needs the operator role",
            message=f"You are signed in as a {me.role.value}. Ask an admin for the operator role.",
        )
    return _render(
        request,
        "launch.html",
        me,
        policies=sorted(POLICIES),
        backends=sorted(BACKENDS),
        knots=list(Knot),
        tightness=list(Tightness),
        positions=list(Position),
        separations=list(Separation),
        default_backend=services(request).settings.backend,
        robot=attached_robot(services(request).settings.robot_config),
    )


def attached_robot(path: Path | None) -> str:
    """One line naming the attached YuMi and PhoXi (from the lab config), for operators choosing a backend."""
    if path is None:
        return "No robot is attached to this service: robot trials need sgtm serve --backend robot --robot-config."
    try:
        s = LabConfig.load(path).summary()
    except LabConfigError as e:
        return f"The lab config cannot be read: {e}"
    return f"Robot: the YuMi at {s['yumi']} and the PhoXi {s['phoxi']} ({path.name})."


@router.get("/trials/{trial_id}")
async def trial_page(request: Request, me: PageUser, trial_id: Annotated[int, Digits]) -> Response:
    async with services(request).sm() as s:
        t = await s.get(Trial, trial_id) if 1 <= trial_id <= MAX_INT else None
        if t is None:
            return _render(
                request,
                "error.html",
                me,
                status_code=404,
                title="No such trial",
                message=f"There is no trial {trial_id}.",
            )
        out = trial_out(t, (await modes_for(s, [t.id]))[t.id])
        failures = [
            failure_out(r)
            for r in (
                await s.scalars(
                    select(FailureRecord).where(FailureRecord.trial_id == trial_id).order_by(FailureRecord.id)
                )
            ).all()
        ]
        n_frames = await s.scalar(select(func.count()).select_from(FrameRecord).where(FrameRecord.trial_id == trial_id))
    boot = {
        "trial": out.model_dump(mode="json"),
        "failures": [f.model_dump(mode="json") for f in failures],
        "canOperate": me.role.allows(Role.OPERATOR),
        "canLabel": me.role.allows(Role.LABELER),
        "me": me.user.username,
    }
    return _render(
        request,
        "trial.html",
        me,
        t=out,
        failures=failures,
        n_frames=n_frames,
        boot=_script_json(boot),
        modes=FAILURE_MODES,
        can_label=boot["canLabel"],
    )


def _script_json(data: Any) -> str:
    """JSON safe inside a <script> element: no character of it can end the element or start markup."""
    return json.dumps(data).replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


@router.get("/label")
async def label_sets_page(request: Request, me: PageUser) -> Response:
    boot = {"canLabel": me.role.allows(Role.LABELER)}
    return _render(request, "label_sets.html", me, boot=_script_json(boot), can_label=boot["canLabel"])


@router.get("/label/{set_id}")
async def label_page(request: Request, me: PageUser, set_id: int, image: int | None = None) -> Response:
    async with services(request).sm() as s:
        ls = await s.get(LabelSet, set_id) if 1 <= set_id <= MAX_INT else None
    if ls is None:
        return _render(
            request,
            "error.html",
            me,
            status_code=404,
            title="No such label set",
            message=f"There is no label set {set_id}.",
        )
    boot = {
        "set": {"id": ls.id, "name": ls.name},
        "image": image if image is not None and 1 <= image <= MAX_INT else None,
        "canLabel": me.role.allows(Role.LABELER),
        "canReview": me.role.allows(Role.OPERATOR),
        "classes": [c.value for c in KnotClass],
    }
    return _render(request, "label.html", me, ls=ls, boot=_script_json(boot), can_label=boot["canLabel"])


@router.get("/training")
async def training_page(request: Request, me: PageUser) -> Response:
    """Training runs and the registry's models; operators launch runs here."""
    from server.vision.learned.config import DEFAULT_ARCH, ROLE_ARCHS

    boot = {
        "canOperate": me.role.allows(Role.OPERATOR),
        "archs": {r.value: [a.value for a in archs] for r, archs in ROLE_ARCHS.items()},
        "defaults": {r.value: a.value for r, a in DEFAULT_ARCH.items()},
    }
    return _render(request, "training.html", me, boot=_script_json(boot), can_operate=boot["canOperate"])


@router.get("/training/{run_id}")
async def training_run_page(request: Request, me: PageUser, run_id: int) -> Response:
    """One run: live progress, loss and validation curves, cancel and resume."""
    async with services(request).sm() as s:
        run = await s.get(TrainingRun, run_id) if 1 <= run_id <= MAX_INT else None
    if run is None:
        return _render(
            request,
            "error.html",
            me,
            status_code=404,
            title="No such training run",
            message=f"There is no training run {run_id}.",
        )
    boot = {"run": run.id, "canOperate": me.role.allows(Role.OPERATOR)}
    return _render(request, "training_run.html", me, run=run, boot=_script_json(boot))


@router.get("/metrics")
async def metrics_page(
    request: Request, me: PageUser, policy: str | None = None, perception: str | None = None, backend: str | None = None
) -> Response:
    policy = policy if policy in POLICIES else None
    perception = perception if perception in BACKENDS else None
    backend = backend if backend in ("sim", "robot") else None
    async with services(request).sm() as s:
        rows = await scored_rows(s, TrialFilters(policy=policy, perception=perception, backend=backend))
    tabs = tables(rows)
    return _render(
        request,
        "metrics.html",
        me,
        n=len(rows),
        tables=[metrics_view.table(t, tabs) for t in (0, 1, 2)],
        charts=metrics_view.charts_of(tabs, rows),
        policy=policy,
        perception=perception,
        backend=backend,
        policies=sorted(POLICIES),
        backends=sorted(BACKENDS),
    )
