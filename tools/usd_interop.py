#!/usr/bin/env python3
"""Opens every USD format furgather writes with Pixar's own library (usd-core).

For each preset given, `furgather export-hair` writes the groom as .usda, .usdc,
.usd and .usdz. Each file must open in Pixar's USD, pass its validators, and
read back with the curve counts and point count furgather reported, with the
same points, widths, displayColor, root normals, up axis and defaultPrim in
every format: the text layer (openusd's text writer) and the binary ones (its
crate writer) are written by separate code, so agreement under Pixar's reader
is a real check of both. Exit status 1 on the first disagreement.

    python3 tools/usd_interop.py target/release/furgather presets/default.toml ...
"""

import re
import subprocess
import sys
import tempfile
from pathlib import Path

import tomllib
import zipfile

from pxr import Usd, UsdGeom, UsdLux, UsdValidation, Vt

FORMATS = ["usda", "usdc", "usd", "usdz"]
ROOT_NORMAL = "primvars:furgather:rootNormal"


def fail(message):
    print(f"usd_interop: {message}", file=sys.stderr)
    sys.exit(1)


def read(path):
    stage = Usd.Stage.Open(str(path))
    if stage is None:
        fail(f"Pixar's USD cannot open {path}")
    errors = UsdValidation.ValidationContext(
        UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    ).Validate(stage)
    if errors:
        fail(f"{path}: " + "; ".join(f"{e.GetName()}: {e.GetMessage()}" for e in errors))
    curves = [UsdGeom.BasisCurves(p) for p in stage.Traverse() if p.IsA(UsdGeom.BasisCurves)]
    if len(curves) != 1:
        fail(f"{path}: {len(curves)} BasisCurves prims, expected 1")
    c = curves[0]
    normals = c.GetPrim().GetAttribute(ROOT_NORMAL).Get()
    return {
        "defaultPrim": str(stage.GetDefaultPrim().GetPath()),
        "upAxis": UsdGeom.GetStageUpAxis(stage),
        "metersPerUnit": UsdGeom.GetStageMetersPerUnit(stage),
        "type": c.GetTypeAttr().Get(),
        "wrap": c.GetWrapAttr().Get(),
        "counts": list(c.GetCurveVertexCountsAttr().Get()),
        "points": c.GetPointsAttr().Get(),
        "widths": c.GetWidthsAttr().Get(),
        "widthsInterpolation": c.GetWidthsInterpolation(),
        "displayColor": c.GetDisplayColorAttr().Get(),
        "displayColorInterpolation": c.GetDisplayColorPrimvar().GetInterpolation(),
        "rootNormals": normals,
        "extent": c.GetExtentAttr().Get(),
    }


def same(a, b):
    if isinstance(a, (Vt.Vec3fArray, Vt.FloatArray)):
        return len(a) == len(b) and all(x == y for x, y in zip(a, b))
    return a == b


def check(furgather, preset, out_dir):
    read_back = {}
    for fmt in FORMATS:
        path = out_dir / f"{Path(preset).stem}.{fmt}"
        run = subprocess.run(
            [furgather, "export-hair", preset, "-o", str(path)],
            capture_output=True, text=True,
        )
        if run.returncode != 0:
            fail(f"export-hair {preset} -o {path} exited {run.returncode}: {run.stderr.strip()}")
        said = re.search(r"\((\d+) strands, (\d+) points", run.stdout)
        if said is None:
            fail(f"export-hair printed no counts: {run.stdout.strip()}")
        strands, points = int(said.group(1)), int(said.group(2))
        got = read(path)
        if len(got["counts"]) != strands or sum(got["counts"]) != points or len(got["points"]) != points:
            fail(f"{path}: Pixar reads {len(got['counts'])} curves and {len(got['points'])} points, "
                 f"furgather wrote {strands} and {points}")
        if len(got["widths"]) != points or len(got["displayColor"]) != strands \
                or got["rootNormals"] is None or len(got["rootNormals"]) != strands:
            fail(f"{path}: primvar lengths do not match the curves")
        if (got["defaultPrim"], got["upAxis"], got["type"], got["wrap"]) != ("/Fur", "Y", "linear", "nonperiodic"):
            fail(f"{path}: defaultPrim/upAxis/type/wrap {got['defaultPrim']} {got['upAxis']} {got['type']} {got['wrap']}")
        if (got["widthsInterpolation"], got["displayColorInterpolation"]) != ("vertex", "uniform"):
            fail(f"{path}: interpolations {got['widthsInterpolation']} {got['displayColorInterpolation']}")
        lo, hi = got["extent"]
        if any(p[i] < lo[i] or p[i] > hi[i] for p in got["points"] for i in range(3)):
            fail(f"{path}: a point lies outside the extent")
        read_back[fmt] = got
        print(f"{path.name}: opens in Pixar's USD {Usd.GetVersion()}, {strands} curves, {points} points")
    text = read_back["usda"]
    for fmt in FORMATS[1:]:
        for key, value in text.items():
            if not same(value, read_back[fmt][key]):
                fail(f"{preset}: {key} differs between .usda and .{fmt} as Pixar reads them")


def check_shot(furgather, preset, out_dir):
    """`export-hair --scene`: the skin, fur, camera and dome light open in
    Pixar's USD, the camera with the preset's field of view and aspect, the
    dome's texture resolving to a file."""
    camera = tomllib.loads(Path(preset).read_text()).get("camera", {})
    fov = camera.get("fov_deg", 30.0)
    aspect = camera.get("width", 480) / camera.get("height", 360)
    for fmt in FORMATS:
        path = out_dir / f"{Path(preset).stem}_shot.{fmt}"
        run = subprocess.run([furgather, "export-hair", preset, "--scene", "-o", str(path)],
                             capture_output=True, text=True)
        if run.returncode != 0:
            fail(f"export-hair --scene {preset} exited {run.returncode}: {run.stderr.strip()}")
        stage = Usd.Stage.Open(str(path))
        if stage is None:
            fail(f"Pixar's USD cannot open {path}")
        errors = UsdValidation.ValidationContext(
            UsdValidation.ValidationRegistry().GetOrLoadAllValidators()).Validate(stage)
        if errors:
            fail(f"{path}: " + "; ".join(f"{e.GetName()}: {e.GetMessage()}" for e in errors))
        kinds = {str(p.GetPath()): p.GetTypeName() for p in stage.Traverse()}
        for prim, kind in [("/Shot/Skin", "Mesh"), ("/Shot/Fur/Strands", "BasisCurves"),
                           ("/Shot/Camera", "Camera"), ("/Shot/Dome", "DomeLight")]:
            if kinds.get(prim) != kind:
                fail(f"{path}: {prim} is {kinds.get(prim)}, not {kind}")
        cam = UsdGeom.Camera(stage.GetPrimAtPath("/Shot/Camera")).GetCamera(Usd.TimeCode.Default())
        got_fov = cam.GetFieldOfView(cam.FOVVertical)
        if abs(got_fov - fov) > 1e-3 or abs(cam.aspectRatio - aspect) > 1e-4:
            fail(f"{path}: Pixar's camera has fov {got_fov}, aspect {cam.aspectRatio}; the preset {fov}, {aspect}")
        tex = UsdLux.DomeLight(stage.GetPrimAtPath("/Shot/Dome")).GetTextureFileAttr().Get()
        if tex is not None and tex.path:
            resolved = tex.resolvedPath or ""
            if fmt == "usdz":
                # Inside a package: resolved as package[entry], held by the archive.
                with zipfile.ZipFile(path) as z:
                    held = resolved.endswith(f"[{tex.path}]") and tex.path in z.namelist()
            else:
                held = Path(resolved).is_file()
            if not held:
                fail(f"{path}: the dome's texture {tex.path} does not resolve ({resolved!r})")
        print(f"{path.name}: the shot opens in Pixar's USD, camera fov {got_fov:.3f}°, texture {tex.path if tex else None}")


def main():
    if len(sys.argv) < 3:
        fail("usage: usd_interop.py FURGATHER PRESET...")
    furgather, presets = sys.argv[1], sys.argv[2:]
    with tempfile.TemporaryDirectory() as tmp:
        for preset in presets:
            check(furgather, preset, Path(tmp))
        check_shot(furgather, presets[0], Path(tmp))
    print(f"usd_interop: every format of {len(presets)} preset(s) opens in Pixar's USD and agrees")


if __name__ == "__main__":
    main()
