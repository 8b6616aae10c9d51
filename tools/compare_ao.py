#!/usr/bin/env python3
"""Mean AO of furgather against Mitsuba 3 (tools/mitsuba_ao.py), over the whole
image and over fully covered pixels.

    furgather render scene.toml --aov ao --ao-samples 256 --exr ao_NAME.exr
    furgather render scene.toml --aov coverage --exr cov_NAME.exr
    python3 tools/mitsuba_ao.py ... mts_NAME ...
    python3 tools/compare_ao.py NAME [NAME ...]

needs numpy and OpenEXR (pip install numpy OpenEXR).
"""
import numpy as np, OpenEXR, Imath, sys
def load(path, ch=None):
    f = OpenEXR.InputFile(path)
    dw = f.header()['dataWindow']; w = dw.max.x - dw.min.x + 1; h = dw.max.y - dw.min.y + 1
    chans = list(f.header()['channels'].keys())
    c = ch or [x for x in chans if x.endswith('R') or x == 'Y' or x.endswith('.R')][0]
    return np.frombuffer(f.channel(c, Imath.PixelType(Imath.PixelType.FLOAT)), np.float32).reshape(h, w), chans
for name in sys.argv[1:]:
    fg, chans = load(f'ao_{name}.exr')
    cov, cc = load(f'cov_{name}.exr')
    m = np.load(f'mts_{name}.npy')
    full = cov > 0.999
    print(name, 'channels', chans[:4], 'coverage ch', cc[:2])
    print(f'  whole image: furgather {fg.mean():.4f}  mitsuba {m.mean():.4f}  ratio {fg.mean()/m.mean():.4f}')
    print(f'  covered px ({full.sum()}): furgather {fg[full].mean():.4f}  mitsuba {m[full].mean():.4f}  ratio {fg[full].mean()/m[full].mean():.4f}')
    flip = m[:, ::-1]
    print(f'  corr {np.corrcoef(fg.ravel(), m.ravel())[0,1]:.4f}  corr if mirrored {np.corrcoef(fg.ravel(), flip.ravel())[0,1]:.4f}')
