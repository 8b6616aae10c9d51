#!/usr/bin/env python3
"""Ambient occlusion of a furgather scene rendered by Mitsuba 3, to cross-check
`furgather render --aov ao` (issue #40, item 6).

A white Lambertian (albedo 1) under a constant environment of radiance 1, direct
light only (path, max_depth 2), is the cosine-weighted unoccluded fraction of the
hemisphere: the AO furgather writes. Strands come from `furgather export-hair`
(.hair, thickness = diameter), written as Mitsuba `linearcurve` (radius); the skin,
if any, is an analytic sphere of radius 1 at the origin.

    pip install mitsuba numpy        (llvm variants need apt libllvm19)
    furgather export-hair scene.toml -o fur.hair
    python3 tools/mitsuba_ao.py llvm_ad_rgb fur.hair mts 320 240 1024 1 \
        '{"origin":[0,0.3,4.8],"target":[0,0,0],"fov":30.0}'

writes mts.npy (the AO image, row 0 at the top) and mts.curves.txt; compare with
tools/compare_ao.py.
"""
import struct, sys, json
import numpy as np
import mitsuba as mi

variant, hair, out, width, height, spp, with_sphere = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5]), int(sys.argv[6]), sys.argv[7] == "1"
cam = json.loads(sys.argv[8]) if len(sys.argv) > 8 else {'origin': [0, 0.6, 4.6], 'target': [0, 0, 0], 'fov': 32.0}
mi.set_variant(variant)

def read_hair(path):
    b = open(path, 'rb').read()
    assert b[:4] == b'HAIR'
    strands, points, flags = struct.unpack_from('<III', b, 4)
    off = 128
    segs = np.frombuffer(b, '<u2', strands, off); off += 2 * strands
    pts = np.frombuffer(b, '<f4', 3 * points, off).reshape(-1, 3); off += 12 * points
    thick = np.frombuffer(b, '<f4', points, off)
    return segs, pts, thick

segs, pts, thick = read_hair(hair)
curves = out + '.curves.txt'
with open(curves, 'w') as f:
    i = 0
    for s in segs:
        for k in range(int(s) + 1):
            p = pts[i + k]
            f.write(f"{p[0]:.7g} {p[1]:.7g} {p[2]:.7g} {0.5 * thick[i + k]:.7g}\n")
        f.write("\n")
        i += int(s) + 1
white = {'type': 'diffuse', 'reflectance': {'type': 'rgb', 'value': [1.0, 1.0, 1.0]}}
scene = {
    'type': 'scene',
    'integrator': {'type': 'path', 'max_depth': 2, 'hide_emitters': False},
    'sensor': {
        'type': 'perspective', 'fov': cam['fov'], 'fov_axis': 'y',
        'to_world': mi.ScalarTransform4f().look_at(origin=cam['origin'], target=cam['target'], up=[0, 1, 0]),
        'film': {'type': 'hdrfilm', 'width': width, 'height': height, 'rfilter': {'type': 'box'}, 'pixel_format': 'rgb'},
        'sampler': {'type': 'independent', 'sample_count': spp},
    },
    'env': {'type': 'constant', 'radiance': {'type': 'rgb', 'value': [1.0, 1.0, 1.0]}},
    'hair': {'type': 'linearcurve', 'filename': curves, 'bsdf': white},
}
if with_sphere:
    scene['skin'] = {'type': 'sphere', 'radius': 1.0, 'bsdf': white}
img = mi.render(mi.load_dict(scene))
arr = np.array(img)[:, :, 0]
np.save(out, arr)
print(json.dumps({'mean': float(arr.mean()), 'shape': arr.shape}))
