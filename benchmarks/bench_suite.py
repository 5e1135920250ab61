"""A generated suite of unseen scenes, each solved in a new ``cdmp solve`` process with
``--method exact`` and with ``--method collocation --points 50``, as a user would; every
certificate is then checked by an independent verifier.

Scenes (seeded, so every run sees the same ones): walls to hop, tunnels, several spheres,
workspaces, moving obstacles, speed and acceleration limits, via points, 2-D strokes, noisy
demonstrations, capsules, cylinders, cones and turned boxes (polytopes) on the path, half of them
under a tilted ceiling (a half-space), and boxes, capsules and cylinders crossing it, with random
sizes, positions, durations and lifts. The verifier re-simulates each result's ``dmp`` block with SciPy's DOP853 (rtol 1e-10) over
``[0, 5 tau]``, sampled 20000 times per ``tau``, and evaluates the scene's geometry with its own
exact signed distances (below, written from the shapes' definitions, not from cdmp's code: a
cylinder's and a cone's from the trapezoid that is their section by a point's half-plane, a
turned box's in its own frame, where cdmp's SDF of a cone or polytope is only a lower bound
outside): a certificate is false if the motion comes closer to an obstacle (or a workspace wall)
than the margin, or breaks a limit, or misses a via point.

Run from the repository (about 2 s per scene on 2 cores: a 108-scene suite took 3-4 min):

    python benchmarks/bench_suite.py [--n 20] [--seed 0] [--kinds K,...]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml
from scipy.integrate import solve_ivp

KINDS = (
    "wall",
    "tunnel",
    "spheres",
    "workspace",
    "moving",
    "limits",
    "via",
    "stroke 2-D",
    "noisy",
    "shapes",
    "moving solid",
)
"""Kinds of scenes, in turn (scene ``i`` is of kind ``i`` modulo their number); the suites up to seed
43 ran the first nine, those of seeds 51 and 59 the first ten (``--kinds`` reproduces them)."""


# ---------------------------------------------------------------------------------- scenes
def min_jerk(start, goal, duration, lift, rng_noise=None, n=201):
    """Demonstration (t (n,), y (n, d)): minimum jerk from ``start`` to ``goal``, plus ``lift``
    (d,) times a bump at mid-motion, plus optional Gaussian noise of that standard deviation."""
    t = np.linspace(0.0, duration, n)
    u = t / duration
    s = u**3 * (10 - 15 * u + 6 * u**2)
    y = np.asarray(start) + np.outer(s, np.subtract(goal, start)) + np.outer(64 * u**3 * (1 - u) ** 3, lift)
    if rng_noise is not None:
        rng, sigma = rng_noise
        y[1:-1] += rng.normal(0.0, sigma, y[1:-1].shape)
    return t, y


def scene(kind, rng):
    """One random scene of ``kind``: (scenario dict without the demonstration, t (n,), y (n, d))."""
    u = rng.uniform
    duration = u(0.8, 2.0)
    length = u(0.4, 1.0)
    start, goal = np.zeros(3), np.array([length, 0.0, 0.0])
    lift = np.array([0.0, 0.0, u(0.02, 0.08)])
    spec = {"zbf": {"gamma": float(u(5.0, 30.0))}, "safe_set": {"margin": 0.005}}

    def on_path(f, off=0.0):  # a point at fraction f of the reach, within off of the path
        return [float(f * length), float(u(-off, off)), float(u(-off, off))]

    def crossing():  # a centre and a velocity that take a shape across the path sideways
        speed = u(0.1, 0.6) / duration
        t_cross = u(0.3, 0.7) * duration
        c = on_path(u(0.3, 0.7))
        c[1] = float(speed * t_cross)
        return c, [0.0, float(-speed), 0.0]

    noise = None
    if kind == "wall":  # a thin wall across the path, its top below the demonstrated lift or above
        top = u(0.01, 0.07)
        spec["safe_set"]["avoid"] = [
            {
                "type": "box",
                "center": [float(u(0.3, 0.7) * length), 0.0, float(top - 0.2)],
                "half_extents": [float(u(0.004, 0.015)), float(u(0.15, 0.4)), 0.2],
                "rounding": 0.003,
            }
        ]
    elif kind == "tunnel":  # a corridor around the path, with a ball in it to pass beside
        w = u(0.06, 0.12)
        spec["safe_set"]["stay_inside"] = [
            {
                "type": "box",
                "center": [length / 2, 0.0, 0.0],
                "half_extents": [length / 2 + 0.1, float(w), float(w)],
            }
        ]
        spec["safe_set"]["avoid"] = [
            {"type": "sphere", "center": on_path(u(0.3, 0.7), 0.02), "radius": float(u(0.2, 0.45) * w)}
        ]
        lift = lift * 0.5
    elif kind == "spheres":  # two or three balls near the path, blended
        spec["safe_set"]["avoid"] = [
            {"type": "sphere", "center": on_path(f, 0.05), "radius": float(u(0.03, 0.08))}
            for f in np.sort(u(0.2, 0.8, rng.integers(2, 4)))
        ]
        spec["safe_set"]["blend"] = float(u(0.0, 0.02))
    elif kind == "workspace":  # a ceiling below the demonstrated lift, and a ball on the path
        spec["safe_set"]["stay_inside"] = [
            {
                "type": "box",
                "center": [length / 2, 0.0, 0.0],
                "half_extents": [length / 2 + 0.2, 0.4, float(u(0.5, 0.9) * lift[2])],
            }
        ]
        spec["safe_set"]["avoid"] = [
            {"type": "sphere", "center": on_path(u(0.3, 0.7), 0.01), "radius": float(u(0.01, 0.03))}
        ]
    elif kind == "moving":  # a ball crossing the path sideways
        c, velocity = crossing()
        spec["safe_set"]["avoid"] = [
            {"type": "sphere", "center": c, "radius": float(u(0.03, 0.07)), "velocity": velocity}
        ]
    elif kind == "limits":  # a ball on the path and a speed (or acceleration) limit near the nominal peak
        spec["safe_set"]["avoid"] = [
            {"type": "sphere", "center": on_path(u(0.3, 0.7), 0.02), "radius": float(u(0.03, 0.08))}
        ]
        peak = 1.875 * length / duration  # of the minimum-jerk profile
        if rng.random() < 0.5:
            spec["limits"] = {"max_speed": float(u(1.0, 1.3) * peak)}
        else:
            spec["limits"] = {"max_acceleration": float(u(1.1, 1.5) * 5.77 * length / duration**2)}
    elif kind == "via":  # pass near a point above the path, beside a ball
        spec["safe_set"]["avoid"] = [
            {"type": "sphere", "center": on_path(u(0.6, 0.8), 0.02), "radius": float(u(0.03, 0.06))}
        ]
        spec["via_points"] = [
            {
                "t": float(0.4 * duration),
                "point": [float(0.35 * length), 0.0, float(u(0.05, 0.12))],
                "tolerance": float(u(0.005, 0.02)),
            }
        ]
    elif kind == "stroke 2-D":  # a planar stroke around a box or a ball
        start, goal = np.zeros(2), np.array([length, u(-0.3, 0.3) * length])
        lift = np.array([0.0, u(-0.05, 0.05)])
        c = [float(u(0.35, 0.65) * goal[0]), float(u(0.35, 0.65) * goal[1])]
        spec["safe_set"]["avoid"] = (
            [{"type": "sphere", "center": c, "radius": float(u(0.02, 0.06))}]
            if rng.random() < 0.5
            else [{"type": "box", "center": c, "half_extents": [float(u(0.01, 0.05)), float(u(0.01, 0.05))]}]
        )
    elif kind == "shapes":  # a capsule, cylinder, cone or turned box on the path; a tilted ceiling
        spec["safe_set"]["avoid"] = [_solid(str(rng.choice(SOLIDS)), on_path(u(0.3, 0.7), 0.02), rng)]
        if rng.random() < 0.5:  # z <= z_mid + k (x - length / 2), below the lift, above both ends
            z_mid, k = u(0.6, 0.9) * lift[2], u(-0.4, 0.4) * lift[2] / length
            n = np.array([-k, 0.0, 1.0])
            offset = (z_mid - k * length / 2) / np.linalg.norm(n)
            spec["safe_set"]["stay_inside"] = [
                {
                    "type": "halfspace",
                    "normal": [float(v) for v in n / np.linalg.norm(n)],
                    "offset": float(offset),
                }
            ]
    elif kind == "moving solid":  # a box, capsule or cylinder crossing the path sideways
        c, velocity = crossing()
        solid = str(rng.choice(["box", "capsule", "cylinder"]))
        shape = (
            {"type": "box", "center": c, "half_extents": _floats(u(0.01, 0.05, 3))}
            if solid == "box"
            else _solid(solid, c, rng)
        )
        spec["safe_set"]["avoid"] = [dict(shape, velocity=velocity)]
    elif kind == "noisy":  # a demonstration with sensor noise, a ball on its path
        noise = (rng, u(0.0005, 0.002))
        spec["safe_set"]["avoid"] = [
            {"type": "sphere", "center": on_path(u(0.3, 0.7), 0.02), "radius": float(u(0.03, 0.07))}
        ]
    t, y = min_jerk(start, goal, duration, lift, noise)
    return spec, t, y


SOLIDS = ("capsule", "cylinder", "cone", "turned box")


def _floats(v):
    """Plain Python numbers, for YAML."""
    return [float(x) for x in v]


def _turned(rng):
    """A random rotation (3, 3)."""
    Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
    return Q * np.sign(np.diag(R))


def _solid(kind, centre, rng):
    """A scenario shape of ``kind`` (one of :data:`SOLIDS`) about ``centre``, at most 11 cm across
    from it in any direction, turned at random (a turned box is a polytope of six faces)."""
    u, c = rng.uniform, np.asarray(centre, float)
    axis = _turned(rng)[:, 0]
    if kind in ("capsule", "cylinder"):
        half = axis * u(0.02, 0.07)
        return {"type": kind, "a": _floats(c - half), "b": _floats(c + half), "radius": float(u(0.01, 0.035))}
    if kind == "cone":
        height = u(0.04, 0.12)
        radii = u(0.0, 0.05, 2)
        radii[rng.integers(0, 2)] = u(0.01, 0.05)  # not both (nearly) zero
        return {
            "type": "cone",
            "base": _floats(c - axis * height / 2),
            "axis": _floats(axis),
            "height": float(height),
            "base_radius": float(radii[0]),
            "top_radius": float(radii[1]),
        }
    R, half = _turned(rng), u(0.01, 0.05, 3)  # |R^T (x - c)| <= half, face by face
    return {
        "type": "polytope",
        "A": [_floats(row) for row in np.vstack([R.T, -R.T])],
        "b": _floats(np.r_[R.T @ c + half, -(R.T @ c) + half]),
    }


def generate(n, seed, kinds=KINDS):
    """``n`` scenes, the ``kinds`` in turn: list of (name, kind, spec, t, y)."""
    rng = np.random.default_rng(seed)
    return [(f"{i:03d}", kinds[i % len(kinds)], *scene(kinds[i % len(kinds)], rng)) for i in range(n)]


# ---------------------------------------------------------------------------------- solving
def solve_in_new_process(path, method_args):
    """Run ``cdmp solve`` in a new process; the result dict, or None if it refused the scene."""
    out = path.with_name(f"{path.stem}.{method_args[1]}.json")
    run = subprocess.run(
        [sys.executable, "-m", "cdmp.cli", "solve", str(path), "--out", str(out), *method_args],
        capture_output=True,
        text=True,
        check=False,
    )
    if run.returncode == 2:
        return None
    if run.returncode not in (0, 1):
        raise RuntimeError(f"cdmp solve {path} {method_args} crashed:\n{run.stderr}")
    return json.loads(out.read_text())


# ---------------------------------------------------------------------------------- the verifier
def true_distance(shape, x, t):
    """Exact signed distance (outside > 0) of the scene's shape at points x (n, d), times t (n,)."""
    kind = shape["type"]
    x = x - np.outer(t, shape.get("velocity", np.zeros(x.shape[1])))  # to where the shape started
    if kind == "halfspace":
        n = np.asarray(shape["normal"], float)
        return (x @ n - shape["offset"]) / np.linalg.norm(n)
    if kind == "polytope":  # the turned box |R^T (x - c)| <= half that _solid writes
        A, b = np.asarray(shape["A"], float), np.asarray(shape["b"], float)
        R = A[:3].T
        c = R @ (0.5 * (b[:3] - b[3:]))
        return _box_distance((x - c) @ R, 0.5 * (b[:3] + b[3:]))
    if kind in ("capsule", "cylinder", "cone"):
        return _around_axis(shape, x)
    c = np.asarray(shape["center"], float)
    if kind == "sphere":
        return np.linalg.norm(x - c, axis=1) - shape["radius"]
    r = shape.get("rounding", 0.0)  # rounded inside the box: the outer size stays half_extents
    return _box_distance(x - c, np.asarray(shape["half_extents"]) - r) - r


def _box_distance(x, half):
    """Signed distance of points x (n, d), in the box's own frame, to the box ``|x| <= half``."""
    q = np.abs(x) - half
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


def _segment_distance(P, a, b):
    """Distance of 2-D points P (n, 2) to the segment a -> b."""
    ab = np.subtract(b, a)
    lam = np.clip((P - a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(P - a - lam[:, None] * ab, axis=1)


def _around_axis(shape, x):
    """Signed distance of points x (n, 3) to a capsule, or to a solid of revolution (a cylinder, a
    cone) from its section by the half-plane of each point: in the coordinates (along the axis,
    from it) the solid is a trapezoid on the axis, whose edges off the axis are its boundary."""
    kind = shape["type"]
    if kind == "cone":
        a, axis = np.asarray(shape["base"], float), np.asarray(shape["axis"], float)
        axis = axis / np.linalg.norm(axis)
        length, r0, r1 = shape["height"], shape["base_radius"], shape["top_radius"]
    else:
        a, b = np.asarray(shape["a"], float), np.asarray(shape["b"], float)
        length = np.linalg.norm(b - a)
        axis, r0 = (b - a) / length, shape["radius"]
        r1 = r0
    along = (x - a) @ axis
    P = np.column_stack([along, np.linalg.norm(x - a - np.outer(along, axis), axis=1)])
    if kind == "capsule":
        return _segment_distance(P, (0.0, 0.0), (length, 0.0)) - r0
    edges = [((0.0, 0.0), (0.0, r0)), ((0.0, r0), (length, r1)), ((length, r1), (length, 0.0))]
    d = np.min([_segment_distance(P, e0, e1) for e0, e1 in edges], axis=0)
    inside = (P[:, 0] >= 0) & (P[:, 0] <= length) & (P[:, 1] <= r0 + (r1 - r0) * P[:, 0] / length)
    return np.where(inside, -d, d)


def verify(result, spec, tau_samples=20000):
    """Re-simulate the result's ``dmp`` block independently; returns (clearance, problems): the
    smallest distance to the unsafe set minus the margin (m), and what the motion breaks."""
    d = result["dmp"]
    W, c, h = np.asarray(d["weights"]), np.asarray(d["centers"]), np.asarray(d["widths"])
    g, y0, tau = np.asarray(d["goal"]), np.asarray(d["y0"]), d["tau"]
    az, bz, as_ = d["alpha_z"], d["beta_z"], d["alpha_s"]
    dim = len(g)

    def forcing(t):
        s = np.exp(-as_ * t / tau)
        psi = np.exp(-h * (s - c) ** 2)
        return s * (psi @ W) / max(psi.sum(), 1e-300)

    def rhs(t, x):
        y, z = x[:dim], x[dim:]
        return np.concatenate([z / tau, (az * (bz * (g - y) - z) + forcing(t)) / tau])

    t = np.linspace(0.0, 5 * tau, 5 * tau_samples + 1)
    sol = solve_ivp(
        rhs,
        (0.0, t[-1]),
        np.concatenate([y0, np.zeros(dim)]),
        method="DOP853",
        t_eval=t,
        rtol=1e-10,
        atol=1e-12,
    )
    y, yd = sol.y[:dim].T, sol.y[dim:].T / tau
    safe = spec["safe_set"]
    dist = [true_distance(s, y, t) for s in safe.get("avoid", [])]
    dist += [-true_distance(s, y, t) for s in safe.get("stay_inside", [])]
    clearance = float(np.min(dist)) - safe.get("margin", 0.0)
    problems = [f"clearance {clearance:.2e} m"] if clearance < -1e-7 else []
    limits = spec.get("limits", {})
    if limits.get("max_speed") is not None:
        speed = np.linalg.norm(yd, axis=1).max()
        if speed > limits["max_speed"] * (1 + 1e-6):
            problems.append(f"speed {speed:.4f} > {limits['max_speed']:.4f}")
    if limits.get("max_acceleration") is not None:
        ydd = np.array([rhs(ti, xi)[dim:] / tau for ti, xi in zip(t[::20], sol.y.T[::20])])
        acc = np.linalg.norm(ydd, axis=1).max()
        if acc > limits["max_acceleration"] * (1 + 1e-3):
            problems.append(f"acceleration {acc:.3f} > {limits['max_acceleration']:.3f}")
    for via in spec.get("via_points", []):
        k = round(via["t"] / t[1])
        miss = np.linalg.norm(y[k] - via["point"])
        if miss > via["tolerance"] * (1 + 1e-6):
            problems.append(f"via point missed by {miss:.4f} > {via['tolerance']}")
    return clearance, problems


# ---------------------------------------------------------------------------------- report
def percentile(values, q):
    return float(np.percentile(values, q)) if values else float("nan")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=108, help="number of scenes (default 108)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--kinds", default=",".join(KINDS), help="the kinds generated in turn, by name, comma-separated"
    )
    args = parser.parse_args()
    kinds = tuple(args.kinds.split(","))
    unknown = sorted(set(kinds) - set(KINDS))
    if unknown:
        parser.error(f"--kinds: unknown {', '.join(unknown)} (known: {', '.join(KINDS)})")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, kind, spec, t, y in generate(args.n, args.seed, kinds):
            csv = Path(tmp) / f"{name}.csv"
            header = "t," + ",".join("xyz"[: y.shape[1]])
            np.savetxt(csv, np.column_stack([t, y]), delimiter=",", header=header, comments="")
            path = Path(tmp) / f"{name}.yaml"
            path.write_text(yaml.safe_dump(dict(spec, demonstration={"file": csv.name})))
            exact = solve_in_new_process(path, ["--method", "exact"])
            colloc = (
                None
                if "via_points" in spec
                else solve_in_new_process(path, ["--method", "collocation", "--points", "50"])
            )
            row = {"name": name, "kind": kind, "exact": exact, "collocation": colloc}
            for method in ("exact", "collocation"):
                if row[method] is not None and row[method]["certified"]:
                    row[f"{method} check"] = verify(row[method], spec)
            rows.append(row)
            e = exact
            print(
                f"{name} {kind:10s} exact {e['status']:13s} {e['timing']['total_s'] * 1e3:7.1f} ms"
                + (
                    ""
                    if colloc is None
                    else f" | collocation {colloc['status']:13s} {colloc['timing']['total_s'] * 1e3:7.1f} ms"
                ),
                file=sys.stderr,
            )
    report(rows)


def _ratios(rows):
    """Collocation's ``timing.total_s`` over the exact method's, on the scenes collocation certifies."""
    return [
        r["collocation"]["timing"]["total_s"] / r["exact"]["timing"]["total_s"]
        for r in rows
        if r["collocation"]["certified"]
    ]


def report(rows):
    exact_ms = [r["exact"]["timing"]["total_s"] * 1e3 for r in rows]
    both = [r for r in rows if r["collocation"] is not None]
    ratios = _ratios(both)
    print(
        f"{len(rows)} scenes; exact certifies {sum(r['exact']['certified'] for r in rows)}, collocation "
        f"(n = 50, {len(both)} scenes without via points) {sum(r['collocation']['certified'] for r in both)}\n"
    )
    print(
        "| kind | scenes | exact certified | collocation certified | exact median ms | exact worst ms | "
        "median ratio |"
    )
    print("|---|---|---|---|---|---|---|")
    for kind in KINDS + ("all",):
        sel = [r for r in rows if kind in ("all", r["kind"])]
        if not sel:
            continue
        ms = [r["exact"]["timing"]["total_s"] * 1e3 for r in sel]
        co = [r for r in sel if r["collocation"] is not None]
        rat = _ratios(co)
        print(
            f"| {kind} | {len(sel)} | {sum(r['exact']['certified'] for r in sel)} | "
            + (f"{sum(r['collocation']['certified'] for r in co)}" if co else "n/a")
            + " | "
            f"{statistics.median(ms):.1f} | {max(ms):.1f} | "
            + (f"{statistics.median(rat):.1f}x" if rat else "n/a")
            + " |"
        )
    print("\n| exact timing.total_s over all scenes | median | 90th percentile | worst |")
    print("|---|---|---|---|")
    print(
        f"| ms | {statistics.median(exact_ms):.1f} | {percentile(exact_ms, 90):.1f} | {max(exact_ms):.1f} |"
    )
    certified_ms = [r["exact"]["timing"]["total_s"] * 1e3 for r in rows if r["exact"]["certified"]]
    print(
        f"| ms, certified scenes only | {statistics.median(certified_ms):.1f} | "
        f"{percentile(certified_ms, 90):.1f} | {max(certified_ms):.1f} |"
    )
    print(
        f"| collocation / exact, scenes collocation certifies | {statistics.median(ratios):.1f}x | "
        f"{percentile(ratios, 10):.1f}x (10th) | {min(ratios):.1f}x (least) |"
    )
    missed = [
        r["name"] + " " + r["kind"]
        for r in both
        if r["collocation"]["certified"] and not r["exact"]["certified"]
    ]
    print(
        f"\nscenes collocation certifies and exact does not: {len(missed)}"
        + (f" ({', '.join(missed)})" if missed else "")
    )
    for method in ("exact", "collocation"):
        checks = [(r["name"], r[f"{method} check"]) for r in rows if f"{method} check" in r]
        false = [(n, p) for n, (_, p) in checks if p]
        least = min((c for _, (c, _) in checks), default=float("nan"))
        print(
            f"independent verifier, {method} certificates: {len(checks)} checked, {len(false)} false"
            + "".join(f"\n  {n}: {'; '.join(p)}" for n, p in false)
            + f"; least clearance beyond the margin {least * 1e3:.3f} mm"
        )


if __name__ == "__main__":
    main()
