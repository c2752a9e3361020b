"""The operator dashboard: server-rendered pages over the same database and rules as the API. Pages need a
signed-in user (else they redirect to the login); what a page offers follows the user's role, and every change
goes through the API, which checks the role again."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Annotated, Any
from urllib.parse import urlencode

from fastapi import APIRouter, Query, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from fastapi.templating import Jinja2Templates
from sqlalchemy import func, select

from server.api import charts
from server.api.deps import Principal, optional_principal, services
from server.api.routes.metrics import table_rows
from server.api.schemas import MAX_INT
from server.api.trial_views import failure_out, modes_for, trial_out
from server.db.models import FailureRecord, Frame, Job, JobStatus, Role, Trial
from server.sgtm.failures import MODE_NAMES
from server.sgtm.metrics import FAILURE_MODES
from server.sgtm.paper import PAPER_TABLES
from server.sgtm.policy import POLICIES
from server.sgtm.protocol import tables
from server.sim.tiers import KNOTS, POSITIONS, SEPARATIONS, TIGHTNESS
from server.vision.backends import BACKENDS

DASHBOARD = Path(__file__).resolve().parents[3] / "dashboard"
PAGE_SIZE = 50
STATUSES = tuple(s.value for s in JobStatus)

templates = Jinja2Templates(directory=DASHBOARD / "templates")
templates.env.globals["MODE_NAMES"] = MODE_NAMES
router = APIRouter(include_in_schema=False)


# Pages may be framed by this site only (the trial page frames the 3-D view)
FRAMING = {"Content-Security-Policy": "frame-ancestors 'self'", "X-Frame-Options": "SAMEORIGIN"}
_SAFE_NEXT = re.compile(r"/(?![/\\])[\x21-\x5b\x5d-\x7e]*")  # a path on this site: no scheme, host, backslash or space


def _login_redirect(request: Request) -> Response:
    target = request.url.path + (f"?{request.url.query}" if request.url.query else "")
    login = "/login?" + urlencode({"next": target})
    if request.headers.get("HX-Request"):  # a background refresh: htmx sends the whole page to the login
        return Response(status_code=401, headers={"HX-Redirect": login})
    return RedirectResponse(login, status_code=303)


def _render(request: Request, name: str, me: Principal | None, status_code: int = 200, **ctx: Any) -> HTMLResponse:
    return templates.TemplateResponse(request, name, {
        "me": me, "can_operate": bool(me and me.role.allows(Role.OPERATOR)),
        "is_admin": bool(me and me.role.allows(Role.ADMIN)), **ctx}, status_code=status_code,
        headers={"Cache-Control": "no-store", **FRAMING})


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
    return _render(request, "error.html", None, status_code=400, title="Sign-in needs JavaScript",
                   message="The login form sends your password with JavaScript. Enable it and reload the page.")


# ---------------------------------------------------------------------- trials list
class _Filters:
    """The trials list's filters from the query string; unknown values mean "any" rather than an error page."""

    def __init__(self, status: str | None, tier: int | None, policy: str | None, perception: str | None,
                 backend: str | None, batch: int | None, page: int) -> None:
        self.status = status if status in STATUSES else None
        self.tier = tier
        self.policy = policy if policy in POLICIES else None
        self.perception = perception if perception in BACKENDS else None
        self.backend = backend if backend in ("sim", "robot") else None
        self.batch = batch
        self.page = page

    def query(self, **override: Any) -> str:
        d = {"status": self.status, "tier": self.tier, "policy": self.policy, "perception": self.perception,
             "backend": self.backend, "batch": self.batch, "page": self.page, **override}
        return urlencode({k: v for k, v in d.items() if v is not None and not (k == "page" and v == 1)})


async def _trial_rows(s, f: _Filters) -> tuple[list, int]:
    q = select(Trial).join(Job, Trial.job_id == Job.id)
    if f.status:
        q = q.where(Job.status == JobStatus(f.status))
    for col, v in ((Trial.tier, f.tier), (Trial.policy, f.policy), (Trial.perception, f.perception),
                   (Trial.backend, f.backend), (Trial.batch_id, f.batch)):
        if v is not None:
            q = q.where(col == v)
    total = await s.scalar(select(func.count()).select_from(q.order_by(None).subquery())) or 0
    rows = (await s.scalars(q.order_by(Trial.id.desc()).limit(PAGE_SIZE).offset((f.page - 1) * PAGE_SIZE))).all()
    modes = await modes_for(s, [t.id for t in rows])
    return [trial_out(t, modes[t.id]) for t in rows], total


def _tier(value: str | None) -> int | None:
    """A tier filter from a form: empty (any) or 0, 1, 2; anything else is ignored."""
    return int(value) if value in ("0", "1", "2") else None


@router.get("/trials")
async def trials_page(request: Request, status: str | None = None,
                      tier: Annotated[str | None, Query(max_length=8)] = None, policy: str | None = None,
                      perception: str | None = None, backend: str | None = None,
                      batch: Annotated[int | None, Query(ge=1, le=MAX_INT)] = None,  # from a batch's link
                      page: Annotated[int, Query(ge=1, le=MAX_INT // PAGE_SIZE)] = 1) -> Response:
    me = await optional_principal(request)
    if me is None:
        return _login_redirect(request)
    f = _Filters(status or None, _tier(tier), policy or None, perception or None, backend or None, batch, page)
    async with services(request).sm() as s:
        rows, total = await _trial_rows(s, f)
    name = "_trial_table.html" if request.headers.get("HX-Request") else "trials.html"
    return _render(request, name, me, trials=rows, total=total, f=f, pages=max(1, -(-total // PAGE_SIZE)),
                   statuses=STATUSES, policies=sorted(POLICIES), backends=sorted(BACKENDS))


@router.get("/trials/new")
async def launch_page(request: Request) -> Response:
    me = await optional_principal(request)
    if me is None:
        return _login_redirect(request)
    if not me.role.allows(Role.OPERATOR):
        return _render(request, "error.html", me, status_code=403, title="Launching needs the operator role",
                       message=f"You are signed in as a {me.role.value}. Ask an admin for the operator role.")
    return _render(request, "launch.html", me, policies=sorted(POLICIES), backends=sorted(BACKENDS), knots=KNOTS,
                   tightness=TIGHTNESS, positions=POSITIONS, separations=SEPARATIONS,
                   default_backend=services(request).settings.backend)


@router.get("/trials/{trial_id}")
async def trial_page(request: Request, trial_id: int) -> Response:
    me = await optional_principal(request)
    if me is None:
        return _login_redirect(request)
    async with services(request).sm() as s:
        t = await s.get(Trial, trial_id) if 1 <= trial_id <= MAX_INT else None
        if t is None:
            return _render(request, "error.html", me, status_code=404, title="No such trial",
                           message=f"There is no trial {trial_id}.")
        out = trial_out(t, (await modes_for(s, [t.id]))[t.id])
        failures = [failure_out(r) for r in (await s.scalars(
            select(FailureRecord).where(FailureRecord.trial_id == trial_id).order_by(FailureRecord.id))).all()]
        n_frames = await s.scalar(select(func.count()).select_from(Frame).where(Frame.trial_id == trial_id))
    boot = {"trial": out.model_dump(mode="json"), "failures": [f.model_dump(mode="json") for f in failures],
            "canOperate": me.role.allows(Role.OPERATOR), "me": me.user.username}
    return _render(request, "trial.html", me, t=out, failures=failures, n_frames=n_frames,
                   boot=_script_json(boot), modes=FAILURE_MODES)


def _script_json(data: Any) -> str:
    """JSON safe inside a <script> element: no character of it can end the element or start markup."""
    return json.dumps(data).replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


# ---------------------------------------------------------------------- metrics
SERIES_COLOURS = {"untangled": "#3e7cb1", "verified termination": "#58a55c"}


def _fmt_rate(r: dict | None) -> str:
    if not r or not r.get("n"):
        return "–"
    lo, hi = r["wilson95"]
    return f"{r['k']}/{r['n']} ({r['rate']:.0%}) [{lo:.0%}–{hi:.0%}]"


def _fmt_paper(v: Any) -> str:
    if v is None:
        return "–"
    if isinstance(v, tuple | list):
        k, n = v
        return f"{k}/{n} ({k / n:.0%})" if n else f"{k}/{n}"
    return f"{v:g}"


def _fmt_num(v: Any) -> str:
    return "–" if v is None else (f"{v:.1f}" if isinstance(v, float) else str(v))


TABLE_ROWS: dict[int, list[tuple[str, str, str]]] = {  # tier -> (label, key, kind)
    0: [("Trials", "trials", "n"), ("Verified termination", "verified", "rate"), ("Actions (mean)",
        "mean_actions", "num"), ("Time to verify (s, mean)", "mean_time_to_verify_s", "num")],
    1: [("Trials", "trials", "n"), ("Untangled", "untangled", "rate"),
        ("Verified, of untangled", "verified_of_untangled", "rate"), ("Actions (mean)", "mean_actions", "num"),
        ("Time to untangle (s, mean)", "mean_time_to_untangle_s", "num"),
        ("Time to verify (s, mean)", "mean_time_to_verify_s", "num")],
    2: [("Trials", "trials", "n"), ("First knot untangled", "untangle_1", "rate"),
        ("Both knots untangled", "untangle_2", "rate"), ("Verified, of untangled", "verified_of_untangled", "rate"),
        ("Actions (mean)", "mean_actions", "num"), ("Time to first knot (s, mean)", "mean_time_to_untangle_1_s",
                                                    "num"),
        ("Time to both knots (s, mean)", "mean_time_to_untangle_2_s", "num"),
        ("Time to verify (s, mean)", "mean_time_to_verify_s", "num")],
}


def _table(tier: int, tabs: dict) -> dict:
    cols = [("all trials", "tier0", PAPER_TABLES["tier0"])] if tier == 0 else [
        (c, f"tier{tier}_{c}", PAPER_TABLES[f"tier{tier}"][c]) for c in ("loose", "dense")] + [
        ("all", f"tier{tier}_all", None)]
    rows = []
    for label, key, kind in TABLE_ROWS[tier]:
        cells = []
        for _name, ours_key, paper in cols:
            ours = tabs.get(ours_key)
            v = ours.get(key) if ours else None
            shown = _fmt_rate(v) if kind == "rate" else _fmt_num(v if ours else None)
            cells.append((shown, _fmt_paper(paper.get(key)) if paper is not None else ""))
        rows.append((label, cells))
    for m in FAILURE_MODES:
        cells = []
        for _name, ours_key, paper in cols:
            ours = tabs.get(ours_key)
            cells.append((_fmt_num(ours["failures"].get(m)) if ours else "–",
                          _fmt_paper(paper.get("failures", {}).get(m)) if paper is not None else ""))
        rows.append((f"Failure mode {m}", cells))
    return {"tier": tier, "columns": [(c, paper is not None) for c, _, paper in cols], "rows": rows}


def _paper_overall(tier: int) -> tuple[float | None, float]:
    """The paper's success and verified-termination rates over a whole tier."""
    if tier == 0:
        k, n = PAPER_TABLES["tier0"]["verified"]
        return None, k / n
    cells = [PAPER_TABLES[f"tier{tier}"][c] for c in ("loose", "dense")]
    key = "untangled" if tier == 1 else "untangle_2"
    n = sum(c["trials"] for c in cells)
    return sum(c[key][0] for c in cells) / n, sum(c["verified_of_untangled"][0] for c in cells) / n


def _charts(tabs: dict, rows: list[dict]) -> dict:
    bars = []
    for tier in (0, 1, 2):
        agg = tabs.get("tier0" if tier == 0 else f"tier{tier}_all")
        p_succ, p_ver = _paper_overall(tier)
        succ = None if agg is None else agg["untangled" if tier < 2 else "untangle_2"]
        ver = None if agg is None else agg["verified"]
        series = [("untangled", succ, p_succ)] if tier > 0 else []  # tier 0 starts untangled
        for name, r, paper in [*series, ("verified termination", ver, p_ver)]:
            if r is None:
                r = {"k": 0, "n": 0, "wilson95": [0.0, 0.0]}
            bars.append(charts.RateBar(f"Tier {tier}", name, r["k"], r["n"], r["wilson95"][0], r["wilson95"][1],
                                       paper))
    times = [r["result"]["time_to_untangle_s"] for r in rows
             if r["spec"]["tier"] > 0 and r["result"].get("untangled") and r["result"].get("time_to_untangle_s")
             is not None]
    counts = {m: sum(m in r["result"].get("failure_modes", []) for r in rows) for m in FAILURE_MODES}
    paper_counts = {m: PAPER_TABLES["tier0"]["failures"].get(m, 0) + sum(
        PAPER_TABLES[f"tier{t}"][c]["failures"].get(m, 0) for t in (1, 2) for c in ("loose", "dense"))
        for m in FAILURE_MODES}
    return {"rates": charts.rate_chart(bars, SERIES_COLOURS, "Success and verified termination per tier "
                                       "(Wilson 95% intervals; dashed: the paper)"),
            "times": charts.histogram(times, "Distribution of time to untangle (tiers 1 and 2)"),
            "failures": charts.count_bars(counts, paper_counts, "Failure-mode counts (dashed: the paper's 36 "
                                          "trials)")}


@router.get("/metrics")
async def metrics_page(request: Request, policy: str | None = None, perception: str | None = None,
                       backend: str | None = None) -> Response:
    me = await optional_principal(request)
    if me is None:
        return _login_redirect(request)
    policy = policy if policy in POLICIES else None
    perception = perception if perception in BACKENDS else None
    backend = backend if backend in ("sim", "robot") else None
    q = select(Trial).join(Job, Trial.job_id == Job.id)
    for col, v in ((Trial.policy, policy), (Trial.perception, perception), (Trial.backend, backend)):
        if v is not None:
            q = q.where(col == v)
    async with services(request).sm() as s:
        rows = await table_rows(s, q)
    tabs = tables(rows)
    return _render(request, "metrics.html", me, n=len(rows), tables=[_table(t, tabs) for t in (0, 1, 2)],
                   charts=_charts(tabs, rows), policy=policy, perception=perception, backend=backend,
                   policies=sorted(POLICIES), backends=sorted(BACKENDS))
