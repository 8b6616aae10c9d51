#!/usr/bin/env python3
"""Writes the USD fixtures under tests/usd_fixtures/ with Pixar's own library
(usd-core), and what that library reports for each: the strands a renderer
would draw (every BasisCurves prim the stage composes, instance proxies
included, at the earliest time sample), their control points, and the world
bounds of those points, in the stage's own up axis and units.

    target/usd-venv/bin/python tools/make_usd_fixtures.py tests/usd_fixtures

The fixtures are committed; tests/usd_fixtures.rs loads each with furgather and
checks it against expected.json. Rerun this only to change the fixtures.
"""

import json
import math
import os
import shutil
import sys
from pathlib import Path

from pxr import Gf, Sdf, Usd, UsdGeom, UsdUtils, Vt


def strand(i, n, length, lean=0.0, up=1):
    """A strand of n control points rooted on a ring, rising along `up` (1: y, 2: z)."""
    a = 2.0 * math.pi * i / 17.0
    r = 0.5 + 0.02 * (i % 5)
    pts = []
    for k in range(n):
        t = k / (n - 1)
        x = r * math.cos(a) + lean * t * t
        h = length * t
        w = r * math.sin(a) + 0.05 * math.sin(3.0 * t + i)
        pts.append(Gf.Vec3f(x, h, w) if up == 1 else Gf.Vec3f(x, w, h))
    return pts


def curves(stage, path, count, n, length=1.0, kind="linear", basis=None, wrap="nonperiodic",
           widths=0.01, up=1, lean=0.0):
    c = UsdGeom.BasisCurves.Define(stage, path)
    c.CreateTypeAttr(kind)
    if basis:
        c.CreateBasisAttr(basis)
    c.CreateWrapAttr(wrap)
    pts = []
    for i in range(count):
        pts += strand(i, n, length, lean, up)
    c.CreateCurveVertexCountsAttr(Vt.IntArray([n] * count))
    c.CreatePointsAttr(Vt.Vec3fArray(pts))
    c.CreateWidthsAttr(Vt.FloatArray([widths]))
    c.SetWidthsInterpolation(UsdGeom.Tokens.constant)
    return c


def new_stage(path, up="Y", meters=1.0):
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, up)
    UsdGeom.SetStageMetersPerUnit(stage, meters)
    return stage


def report(path):
    """What Pixar's USD says the file holds."""
    stage = Usd.Stage.Open(str(path))
    if stage is None:
        sys.exit(f"Pixar's USD cannot open {path}")
    earliest = Usd.TimeCode.EarliestTime()
    xf = UsdGeom.XformCache(earliest)
    strands = points = 0
    lo = [math.inf] * 3
    hi = [-math.inf] * 3
    for prim in Usd.PrimRange.Stage(stage, Usd.TraverseInstanceProxies()):
        if not prim.IsA(UsdGeom.BasisCurves):
            continue
        c = UsdGeom.BasisCurves(prim)
        counts = c.GetCurveVertexCountsAttr().Get(earliest)
        pts = c.GetPointsAttr().Get(earliest)
        m = xf.GetLocalToWorldTransform(prim)
        strands += len(counts)
        points += len(pts)
        for p in pts:
            q = m.Transform(Gf.Vec3d(p))
            for i in range(3):
                lo[i] = min(lo[i], q[i])
                hi[i] = max(hi[i], q[i])
    return {
        "strands": strands,
        "control_points": points,
        "bounds": [lo, hi],
        "up_axis": UsdGeom.GetStageUpAxis(stage),
        "meters_per_unit": UsdGeom.GetStageMetersPerUnit(stage),
        "usd_version": ".".join(map(str, Usd.GetVersion())),
    }


def main():
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "tests/usd_fixtures")
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    made = {}

    # Binary crate and text layers of the same groom, linear curves.
    for name in ["linear.usdc", "linear.usda"]:
        s = new_stage(out / name)
        curves(s, "/Groom/Hair", 24, 6)
        s.SetDefaultPrim(s.GetPrimAtPath("/Groom"))
        s.GetRootLayer().Save()
        made[name] = None

    # A groom pulled in by a reference, and another by a payload, moved by an
    # xform on the referencing prim.
    s = new_stage(out / "asset.usda")
    curves(s, "/Asset/Hair", 12, 5)
    s.SetDefaultPrim(s.GetPrimAtPath("/Asset"))
    s.GetRootLayer().Save()
    s = new_stage(out / "referenced.usda")
    p = UsdGeom.Xform.Define(s, "/World/Ref")
    p.AddTranslateOp().Set(Gf.Vec3d(2.0, 0.0, 0.0))
    p.GetPrim().GetReferences().AddReference("./asset.usda")
    q = UsdGeom.Xform.Define(s, "/World/Load")
    q.AddTranslateOp().Set(Gf.Vec3d(-2.0, 0.0, 0.0))
    q.GetPrim().GetPayloads().AddPayload("./asset.usda")
    s.GetRootLayer().Save()
    made["referenced.usda"] = None

    # Sublayers: a stronger and a weaker layer, each adding a groom.
    for name, path in [("sub_a.usda", "/A/Hair"), ("sub_b.usda", "/B/Hair")]:
        s = new_stage(out / name)
        curves(s, path, 8, 4, length=0.5 if name == "sub_a.usda" else 0.8)
        s.GetRootLayer().Save()
    s = new_stage(out / "sublayered.usda")
    s.GetRootLayer().subLayerPaths.append("./sub_a.usda")
    s.GetRootLayer().subLayerPaths.append("./sub_b.usda")
    s.GetRootLayer().Save()
    made["sublayered.usda"] = None

    # Variants: a density variant set, the dense one selected.
    s = new_stage(out / "variants.usda")
    root = UsdGeom.Xform.Define(s, "/Groom").GetPrim()
    vs = root.GetVariantSets().AddVariantSet("density")
    for v, count in [("sparse", 6), ("dense", 30)]:
        vs.AddVariant(v)
        vs.SetVariantSelection(v)
        with vs.GetVariantEditContext():
            curves(s, "/Groom/Hair", count, 4)
    vs.SetVariantSelection("dense")
    s.GetRootLayer().Save()
    made["variants.usda"] = None

    # Instanceable prims: three instances of one groom asset.
    s = new_stage(out / "instanced.usda")
    for i in range(3):
        x = UsdGeom.Xform.Define(s, f"/World/Tuft{i}")
        x.AddTranslateOp().Set(Gf.Vec3d(3.0 * i, 0.0, 0.0))
        x.GetPrim().GetReferences().AddReference("./asset.usda")
        x.GetPrim().SetInstanceable(True)
    s.GetRootLayer().Save()
    made["instanced.usda"] = None

    # A Z-up stage in centimetres (as Maya and many DCCs write), strands along +Z.
    s = new_stage(out / "zup_cm.usda", up="Z", meters=0.01)
    curves(s, "/Groom/Hair", 10, 5, length=25.0, widths=0.5, up=2)
    s.GetRootLayer().Save()
    made["zup_cm.usda"] = None

    # Cubic bases: nonperiodic bspline and catmullRom, pinned bspline, bezier.
    s = new_stage(out / "cubic.usda")
    curves(s, "/Groom/Bspline", 6, 6, kind="cubic", basis="bspline", lean=0.3)
    curves(s, "/Groom/CatmullRom", 6, 6, kind="cubic", basis="catmullRom", lean=0.3)
    curves(s, "/Groom/PinnedBspline", 6, 5, kind="cubic", basis="bspline", wrap="pinned", lean=0.3)
    curves(s, "/Groom/Bezier", 6, 7, kind="cubic", basis="bezier", lean=0.3)
    s.GetRootLayer().Save()
    made["cubic.usda"] = None

    # Time samples: points animated over frames 1..3; the earliest is read.
    s = new_stage(out / "animated.usda")
    c = curves(s, "/Groom/Hair", 8, 4)
    base = list(c.GetPointsAttr().Get())
    c.GetPointsAttr().Clear()
    for frame in [3.0, 1.0, 2.0]:
        c.GetPointsAttr().Set(Vt.Vec3fArray([p + Gf.Vec3f(0.0, 0.0, frame) for p in base]), frame)
    s.SetStartTimeCode(1.0)
    s.SetEndTimeCode(3.0)
    s.GetRootLayer().Save()
    made["animated.usda"] = None

    # A packaged .usdz of the crate layer.
    if not UsdUtils.CreateNewUsdzPackage(str(out / "linear.usdc"), str(out / "packaged.usdz")):
        sys.exit("usdz packaging failed")
    made["packaged.usdz"] = None

    expected = {name: report(out / name) for name in sorted(made)}
    (out / "expected.json").write_text(json.dumps(expected, indent=1) + "\n")
    size = sum(f.stat().st_size for f in out.iterdir())
    print(f"wrote {len(made)} fixtures ({size} bytes) and expected.json to {out}")


if __name__ == "__main__":
    main()
