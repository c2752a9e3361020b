"""Compiled ray casting of capsules and boxes into a depth buffer (the renderer's inner loops).

Each primitive is drawn only inside its projected screen box, so a frame costs about the number of pixels the
cable and grippers cover. Rays are scaled so the ray parameter equals depth along the optical axis.
"""

from __future__ import annotations

import math

import numba
import numpy as np

# Capsule rows: ax ay az bx by bz radius. Box rows: centre(3), rotation (row-major, columns = box axes), half sizes.
CAPSULE_WIDTH = 7
BOX_WIDTH = 15


@numba.njit(cache=True, inline="always", error_model="numpy", fastmath=True)
def _project(px, py, pz, o, rot, fx, fy, cx, cy):  # pragma: no cover - compiled
    dx, dy, dz = px - o[0], py - o[1], pz - o[2]
    x = rot[0, 0] * dx + rot[1, 0] * dy + rot[2, 0] * dz
    y = rot[0, 1] * dx + rot[1, 1] * dy + rot[2, 1] * dz
    z = rot[0, 2] * dx + rot[1, 2] * dy + rot[2, 2] * dz
    if z <= 1e-6:
        return 0.0, 0.0, z
    return fx * x / z + cx, fy * y / z + cy, z


@numba.njit(cache=True, inline="always", error_model="numpy", fastmath=True)
def _ray_dir(u, v, rot, fx, fy, cx, cy):  # pragma: no cover - compiled
    a = (u - cx) / fx
    b = (v - cy) / fy
    return (
        rot[0, 0] * a + rot[0, 1] * b + rot[0, 2],
        rot[1, 0] * a + rot[1, 1] * b + rot[1, 2],
        rot[2, 0] * a + rot[2, 1] * b + rot[2, 2],
    )


@numba.njit(cache=True, inline="always", error_model="numpy", fastmath=True)
def _hit_capsule(o, dx, dy, dz, a, b, r):  # pragma: no cover - compiled
    """Nearest hit (t along the unnormalised ray, axial fraction, normal) of a ray with a capsule; t < 0: miss."""
    bax, bay, baz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    oax, oay, oaz = o[0] - a[0], o[1] - a[1], o[2] - a[2]
    baba = bax * bax + bay * bay + baz * baz
    bard = bax * dx + bay * dy + baz * dz
    baoa = bax * oax + bay * oay + baz * oaz
    rdoa = dx * oax + dy * oay + dz * oaz
    rdrd = dx * dx + dy * dy + dz * dz
    oaoa = oax * oax + oay * oay + oaz * oaz
    t = -1.0
    frac = 0.0
    aa = baba * rdrd - bard * bard
    if baba > 1e-18 and aa > 1e-18:
        bb = baba * rdoa - baoa * bard
        cc = baba * oaoa - baoa * baoa - r * r * baba
        h = bb * bb - aa * cc
        if h >= 0.0:
            tt = (-bb - math.sqrt(h)) / aa
            y = baoa + tt * bard
            if 0.0 < y < baba and tt > 0.0:
                t = tt
                frac = y / baba
    if t < 0.0:
        # End caps: the sphere at whichever end the ray meets first.
        best = -1.0
        for end in range(2):
            ex = a[0] if end == 0 else b[0]
            ey = a[1] if end == 0 else b[1]
            ez = a[2] if end == 0 else b[2]
            ocx, ocy, ocz = o[0] - ex, o[1] - ey, o[2] - ez
            bq = (dx * ocx + dy * ocy + dz * ocz) / rdrd
            cq = (ocx * ocx + ocy * ocy + ocz * ocz - r * r) / rdrd
            hq = bq * bq - cq
            if hq >= 0.0:
                tq = -bq - math.sqrt(hq)
                if tq > 0.0 and (best < 0.0 or tq < best):
                    best = tq
                    frac = float(end)
        t = best
    if t < 0.0:
        return -1.0, 0.0, 0.0, 0.0, 0.0
    px, py, pz = o[0] + t * dx, o[1] + t * dy, o[2] + t * dz
    qx, qy, qz = a[0] + frac * bax, a[1] + frac * bay, a[2] + frac * baz
    nx, ny, nz = px - qx, py - qy, pz - qz
    nn = math.sqrt(nx * nx + ny * ny + nz * nz) + 1e-12
    return t, frac, nx / nn, ny / nn, nz / nn


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _hit_box(o, dx, dy, dz, box):  # pragma: no cover - compiled
    """Nearest hit (t, normal) of a ray with an oriented box; t < 0: miss."""
    tmin = -1e30
    tmax = 1e30
    axis = -1
    sgn = 1.0
    for k in range(3):
        ax, ay, az = box[3 + k], box[6 + k], box[9 + k]  # column k of the row-major rotation
        e = ax * (box[0] - o[0]) + ay * (box[1] - o[1]) + az * (box[2] - o[2])
        f = ax * dx + ay * dy + az * dz
        hk = box[12 + k]
        if abs(f) > 1e-12:
            t1 = (e - hk) / f
            t2 = (e + hk) / f
            if t1 > t2:
                t1, t2 = t2, t1
            if t1 > tmin:
                tmin = t1
                axis = k
                sgn = -1.0 if f > 0 else 1.0  # the entered face faces the ray
            tmax = min(tmax, t2)
            if tmin > tmax or tmax < 0.0:
                return -1.0, 0.0, 0.0, 0.0
        elif -e - hk > 0.0 or -e + hk < 0.0:
            return -1.0, 0.0, 0.0, 0.0
    if tmin <= 0.0 or axis < 0:
        return -1.0, 0.0, 0.0, 0.0
    return tmin, sgn * box[3 + axis], sgn * box[6 + axis], sgn * box[9 + axis]


@numba.njit(cache=True, inline="always", error_model="numpy", fastmath=True)
def _box_corner(bx, k):  # pragma: no cover - compiled
    """Corner k (0-7, one bit per axis) of a box row."""
    sx = 1.0 if k & 1 else -1.0
    sy = 1.0 if k & 2 else -1.0
    sz = 1.0 if k & 4 else -1.0
    return (
        bx[0] + sx * bx[12] * bx[3] + sy * bx[13] * bx[4] + sz * bx[14] * bx[5],
        bx[1] + sx * bx[12] * bx[6] + sy * bx[13] * bx[7] + sz * bx[14] * bx[8],
        bx[2] + sx * bx[12] * bx[9] + sy * bx[13] * bx[10] + sz * bx[14] * bx[11],
    )


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _bbox(pts_u, pts_v, pad, w, h):  # pragma: no cover - compiled
    u0 = max(0, math.floor(min(pts_u) - pad))
    u1 = min(w - 1, math.ceil(max(pts_u) + pad))
    v0 = max(0, math.floor(min(pts_v) - pad))
    v1 = min(h - 1, math.ceil(max(pts_v) + pad))
    return u0, u1, v0, v1


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def cast(o, rot, fx, fy, cx, cy, caps, boxes, light, t_buf, prim, frac, cos_view, cos_light, shade):  # pragma: no cover
    """Draw capsules then boxes into the buffers (nearest hit wins); ``light`` is the projector position.

    prim gets the capsule index, or len(caps) + box index; frac the axial fraction on a capsule. With ``shade``
    off only depth is drawn (the projector's shadow map).
    """
    h, w = t_buf.shape
    ncap = caps.shape[0]
    us = np.empty(8)
    vs = np.empty(8)
    ca = np.empty(3)
    cb = np.empty(3)
    ua = va = su = sv = ss = rad = 0.0
    for i in range(ncap + boxes.shape[0]):
        if i < ncap:
            c = caps[i]
            ua, va, za = _project(c[0], c[1], c[2], o, rot, fx, fy, cx, cy)
            ub, vb, zb = _project(c[3], c[4], c[5], o, rot, fx, fy, cx, cy)
            zmin = min(za, zb) - c[6]
            if zmin <= 1e-3:
                continue
            us[0], us[1], vs[0], vs[1] = ua, ub, va, vb
            rad = c[6] * max(fx, fy) / zmin * 1.15 + 1.0  # off-axis spheres project slightly stretched
            u0, u1, v0, v1 = _bbox(us[:2], vs[:2], rad + 0.5, w, h)
            su, sv = ub - ua, vb - va
            ss = su * su + sv * sv
            ca[0], ca[1], ca[2] = c[0], c[1], c[2]
            cb[0], cb[1], cb[2] = c[3], c[4], c[5]
        else:
            bx = boxes[i - ncap]
            zmin = 1e30
            for k in range(8):
                px, py, pz = _box_corner(bx, k)
                us[k], vs[k], zk = _project(px, py, pz, o, rot, fx, fy, cx, cy)
                zmin = min(zmin, zk)
            if zmin <= 1e-3:
                continue
            u0, u1, v0, v1 = _bbox(us, vs, 1.5, w, h)
        if u0 > u1 or v0 > v1:
            continue
        for v in range(v0, v1 + 1):
            for u in range(u0, u1 + 1):
                if i < ncap:
                    # Cheap 2-D reject: the pixel is farther from the projected axis than the projected radius.
                    pu, pv = u - ua, v - va
                    q = (pu * su + pv * sv) / ss if ss > 1e-12 else 0.0
                    q = min(1.0, max(0.0, q))
                    eu, ev = pu - q * su, pv - q * sv
                    if eu * eu + ev * ev > rad * rad:
                        continue
                dx, dy, dz = _ray_dir(float(u), float(v), rot, fx, fy, cx, cy)
                if i < ncap:
                    t, fr, nx, ny, nz = _hit_capsule(o, dx, dy, dz, ca, cb, caps[i, 6])
                else:
                    t, nx, ny, nz = _hit_box(o, dx, dy, dz, boxes[i - ncap])
                    fr = 0.0
                if t <= 0.0 or t >= t_buf[v, u]:
                    continue
                t_buf[v, u] = t
                if not shade:
                    continue
                prim[v, u] = i
                frac[v, u] = fr
                norm = math.sqrt(dx * dx + dy * dy + dz * dz)
                cos_view[v, u] = abs(nx * dx + ny * dy + nz * dz) / norm
                lx = light[0] - (o[0] + t * dx)
                ly = light[1] - (o[1] + t * dy)
                lz = light[2] - (o[2] + t * dz)
                ln = math.sqrt(lx * lx + ly * ly + lz * lz) + 1e-12
                cos_light[v, u] = (nx * lx + ny * ly + nz * lz) / ln


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def affected_rects(o, rot, fx, fy, cx, cy, proj_o, caps, boxes, table, floor_z, w, h):  # pragma: no cover
    """Screen rectangle (u0, u1, v0, v1) each primitive can change: its own box joined with its shadow's box.

    The shadow of anything lands between the object and the table top (z = 0, ``table`` = x0, x1, y0, y1), or the
    floor at ``floor_z`` where the projector's ray misses the table. Empty: u0 > u1.
    """
    ncap = caps.shape[0]
    rects = np.empty((ncap + boxes.shape[0], 4), dtype=np.int64)
    us = np.empty(16)
    vs = np.empty(16)
    for i in range(ncap + boxes.shape[0]):
        m = 0
        pad = 1.5
        for k in range(2 if i < ncap else 8):
            if i < ncap:
                px, py, pz = caps[i, 3 * k], caps[i, 3 * k + 1], caps[i, 3 * k + 2]
            else:
                px, py, pz = _box_corner(boxes[i - ncap], k)
            ua, va, za = _project(px, py, pz, o, rot, fx, fy, cx, cy)
            us[m], vs[m] = ua, va
            m += 1
            # Where the projector ray through this point meets the ground plane.
            hz = proj_o[2] - pz
            if hz > 1e-6 and pz > floor_z:
                ground = 0.0
                f = pz / hz
                gx = px + (px - proj_o[0]) * f
                gy = py + (py - proj_o[1]) * f
                if pz < 0.0 or not (table[0] <= gx <= table[1] and table[2] <= gy <= table[3]):
                    ground = floor_z
                    f = (pz - floor_z) / hz
                    gx = px + (px - proj_o[0]) * f
                    gy = py + (py - proj_o[1]) * f
                ub, vb, zb = _project(gx, gy, ground, o, rot, fx, fy, cx, cy)
                if zb > 0.0:
                    us[m], vs[m] = ub, vb
                    m += 1
            if za <= 1e-3:
                m = 0
                break
            if i < ncap:
                pad = max(pad, caps[i, 6] * max(fx, fy) / max(za - caps[i, 6], 1e-3) + 1.5)
        if m == 0:
            rects[i, 0], rects[i, 1], rects[i, 2], rects[i, 3] = 1, 0, 1, 0
            continue
        u0, u1, v0, v1 = _bbox(us[:m], vs[:m], pad, w, h)
        rects[i, 0], rects[i, 1], rects[i, 2], rects[i, 3] = u0, u1, v0, v1
    return rects


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def mark(rects, pad, mask, lo, hi):  # pragma: no cover - compiled
    """Set the mask inside every rectangle grown by ``pad`` pixels; lo/hi get each row's first and last marked
    column (lo > hi for an unmarked row), so later passes scan only those spans."""
    h, w = mask.shape
    for v in range(h):
        lo[v] = w
        hi[v] = -1
    for i in range(rects.shape[0]):
        if rects[i, 0] > rects[i, 1]:
            continue
        u0, u1 = max(rects[i, 0] - pad, 0), min(rects[i, 1] + pad, w - 1)
        for v in range(max(rects[i, 2] - pad, 0), min(rects[i, 3] + pad, h - 1) + 1):
            lo[v] = min(lo[v], u0)
            hi[v] = max(hi[v], u1)
            for u in range(u0, u1 + 1):
                mask[v, u] = True


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def shadow(o, rays, t_buf, proj_o, rot, fx, fy, cx, cy, proj_t, bias, dirty, lo, hi, out):  # pragma: no cover
    """Mark the dirty pixels whose surface the projector cannot see (a nearer hit on the projector's ray)."""
    hp, wp = proj_t.shape
    for v in range(t_buf.shape[0]):
        for u in range(lo[v], hi[v] + 1):
            if not dirty[v, u]:
                continue
            t = t_buf[v, u]
            px = o[0] + t * rays[v, u, 0]
            py = o[1] + t * rays[v, u, 1]
            pz = o[2] + t * rays[v, u, 2]
            up, vp, zp = _project(px, py, pz, proj_o, rot, fx, fy, cx, cy)
            iu = int(up + 0.5)
            iv = int(vp + 0.5)
            out[v, u] = zp > 0.0 and 0 <= iu < wp and 0 <= iv < hp and proj_t[iv, iu] < zp - bias
