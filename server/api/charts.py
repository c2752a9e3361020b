"""Small SVG charts for the metrics page, drawn on the server: they need no script, print well, and screenshots
show them exactly as the browser does."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from html import escape

from markupsafe import Markup

INK, GRID, MUTED = "#1f2933", "#d9dee3", "#7b8794"


@dataclass(frozen=True)
class RateBar:
    group: str  # x-axis group, e.g. "Tier 1"
    series: str  # e.g. "untangled"
    k: int
    n: int
    lo: float
    hi: float
    paper: float | None = None  # the paper's rate, drawn as a tick


def _frame(w: int, h: int, title: str, body: str) -> Markup:
    return Markup(
        f'<svg class="chart" viewBox="0 0 {w} {h}" width="{w}" height="{h}" role="img" '
        f'aria-label="{escape(title)}" xmlns="http://www.w3.org/2000/svg"><title>{escape(title)}</title>'
        f"{body}</svg>"
    )


def rate_chart(bars: Sequence[RateBar], colours: dict[str, str], title: str, w: int = 520, h: int = 240) -> Markup:
    """Grouped bars of rates (0-1) with Wilson 95 % whiskers and the paper's rate as a dark tick."""
    left, right, top, bottom = 40, 10, 24, 36
    ph = h - top - bottom
    groups = list(dict.fromkeys(b.group for b in bars))
    series = list(dict.fromkeys(b.series for b in bars))
    out = []
    for i in range(6):
        y = top + ph - ph * i / 5
        out.append(
            f'<line x1="{left}" x2="{w - right}" y1="{y:.1f}" y2="{y:.1f}" stroke="{GRID}"/>'
            f'<text x="{left - 6}" y="{y + 4:.1f}" text-anchor="end" font-size="11" fill="{MUTED}">'
            f"{i * 20}%</text>"
        )
    gw = (w - left - right) / max(len(groups), 1)
    bw = min(36.0, gw * 0.8 / max(len(series), 1))
    for gi, g in enumerate(groups):
        x0 = left + gi * gw + (gw - bw * len(series)) / 2
        out.append(
            f'<text x="{left + gi * gw + gw / 2:.1f}" y="{h - bottom + 16}" text-anchor="middle" '
            f'font-size="12" fill="{INK}">{escape(g)}</text>'
        )
        for si, sname in enumerate(series):
            b = next((b for b in bars if b.group == g and b.series == sname), None)
            if b is None:
                continue
            x = x0 + si * bw
            rate = b.k / b.n if b.n else 0.0
            y = top + ph * (1 - rate)
            tip = f"{sname} {g}: {b.k}/{b.n} (95% CI {b.lo:.0%}–{b.hi:.0%})"
            if b.paper is not None:
                tip += f"; paper {b.paper:.0%}"
            out.append(
                f'<g><title>{escape(tip)}</title><rect x="{x + 2:.1f}" y="{y:.1f}" width="{bw - 4:.1f}" '
                f'height="{top + ph - y:.1f}" fill="{colours.get(sname, MUTED)}" opacity="0.85"/>'
            )
            if b.n:
                ylo, yhi, cx = top + ph * (1 - b.lo), top + ph * (1 - b.hi), x + bw / 2
                out.append(
                    f'<line x1="{cx:.1f}" x2="{cx:.1f}" y1="{ylo:.1f}" y2="{yhi:.1f}" stroke="{INK}"/>'
                    f'<line x1="{cx - 4:.1f}" x2="{cx + 4:.1f}" y1="{ylo:.1f}" y2="{ylo:.1f}" '
                    f'stroke="{INK}"/><line x1="{cx - 4:.1f}" x2="{cx + 4:.1f}" y1="{yhi:.1f}" '
                    f'y2="{yhi:.1f}" stroke="{INK}"/>'
                )
            if b.paper is not None:
                yp = top + ph * (1 - b.paper)
                out.append(
                    f'<line x1="{x + 1:.1f}" x2="{x + bw - 1:.1f}" y1="{yp:.1f}" y2="{yp:.1f}" '
                    f'stroke="{INK}" stroke-width="3" stroke-dasharray="4 2"/>'
                )
            out.append("</g>")
    lx = left
    for sname in series:
        out.append(
            f'<rect x="{lx}" y="6" width="10" height="10" fill="{colours.get(sname, MUTED)}"/>'
            f'<text x="{lx + 14}" y="15" font-size="11" fill="{INK}">{escape(sname)}</text>'
        )
        lx += 18 + 7 * len(sname)
    out.append(
        f'<line x1="{lx}" x2="{lx + 14}" y1="11" y2="11" stroke="{INK}" stroke-width="3" '
        f'stroke-dasharray="4 2"/><text x="{lx + 18}" y="15" font-size="11" fill="{INK}">paper</text>'
    )
    return _frame(w, h, title, "".join(out))


def histogram(
    values: Sequence[float],
    title: str,
    unit: str = "s",
    bins: int = 10,
    w: int = 520,
    h: int = 220,
    colour: str = "#3e7cb1",
) -> Markup:
    """Counts of ``values`` in equal-width bins from 0 to the largest value."""
    left, right, top, bottom = 34, 10, 12, 36
    pw, ph = w - left - right, h - top - bottom
    if not values:
        return _frame(
            w,
            h,
            title,
            f'<text x="{w / 2}" y="{h / 2}" text-anchor="middle" fill="{MUTED}">no untangled trials yet</text>',
        )
    hi = max(max(values), 1e-9)
    width = hi / bins
    counts = [0] * bins
    for v in values:
        counts[min(int(v / width), bins - 1)] += 1
    cmax = max(counts)
    out = []
    for i, c in enumerate(counts):
        x = left + pw * i / bins
        bh = ph * c / cmax
        out.append(
            f'<g><title>{i * width:.0f}–{(i + 1) * width:.0f} {unit}: {c}</title><rect x="{x + 1:.1f}" '
            f'y="{top + ph - bh:.1f}" width="{pw / bins - 2:.1f}" height="{bh:.1f}" fill="{colour}"/></g>'
        )
    for i in range(0, bins + 1, 2):
        x = left + pw * i / bins
        out.append(
            f'<text x="{x:.1f}" y="{h - bottom + 14}" text-anchor="middle" font-size="11" fill="{MUTED}">'
            f"{i * width:.0f}</text>"
        )
    out.append(
        f'<text x="{left + pw / 2}" y="{h - 4}" text-anchor="middle" font-size="11" fill="{INK}">'
        f"time to untangle ({unit}), n = {len(values)}</text>"
        f'<text x="{left - 6}" y="{top + 10}" text-anchor="end" font-size="11" fill="{MUTED}">{cmax}</text>'
        f'<line x1="{left}" x2="{w - right}" y1="{top + ph}" y2="{top + ph}" stroke="{INK}"/>'
    )
    return _frame(w, h, title, "".join(out))


def count_bars(
    counts: dict[str, int],
    paper: dict[str, int] | None,
    title: str,
    w: int = 520,
    h: int = 220,
    colour: str = "#c05746",
) -> Markup:
    """One bar per key (ours), with the paper's count as a dashed tick."""
    left, right, top, bottom = 34, 10, 12, 30
    pw, ph = w - left - right, h - top - bottom
    keys = list(counts)
    cmax = max([*counts.values(), *(paper or {}).values(), 1])
    bw = pw / max(len(keys), 1)
    out = []
    for i, k in enumerate(keys):
        x = left + i * bw
        c = counts[k]
        bh = ph * c / cmax
        p = (paper or {}).get(k)
        tip = f"mode {k}: {c}" + (f" (paper {p})" if p is not None else "")
        out.append(
            f'<g><title>{escape(tip)}</title><rect x="{x + bw * 0.2:.1f}" y="{top + ph - bh:.1f}" '
            f'width="{bw * 0.6:.1f}" height="{bh:.1f}" fill="{colour}"/>'
            f'<text x="{x + bw / 2:.1f}" y="{top + ph - bh - 3:.1f}" text-anchor="middle" font-size="11" '
            f'fill="{INK}">{c}</text></g>'
        )
        if p is not None:
            yp = top + ph * (1 - p / cmax)
            out.append(
                f'<line x1="{x + bw * 0.15:.1f}" x2="{x + bw * 0.85:.1f}" y1="{yp:.1f}" y2="{yp:.1f}" '
                f'stroke="{INK}" stroke-width="3" stroke-dasharray="4 2"/>'
            )
        out.append(
            f'<text x="{x + bw / 2:.1f}" y="{h - bottom + 16}" text-anchor="middle" font-size="12" '
            f'fill="{INK}">{escape(k)}</text>'
        )
    out.append(f'<line x1="{left}" x2="{w - right}" y1="{top + ph}" y2="{top + ph}" stroke="{INK}"/>')
    return _frame(w, h, title, "".join(out))
