"""Writes assets/hdri/axes.exr: an equirectangular environment where every direction has the
colour of its dominant axis, in bevy_prism's mapping (u = 0.5 at -Z, u grows towards +X,
v = 0 at +Y). A camera that sees it shows which world axis each pixel looks along, so it checks
the orientation of both renderers (tests/render/evaluation.rs predicts it from geometry).

    python reference/make_axes_hdri.py
"""

import os

import numpy as np
import mitsuba as mi

mi.set_variant("scalar_rgb")

# Keep in step with AXIS_COLOURS in tests/render/evaluation.rs: +X, -X, +Y, -Y, +Z, -Z.
AXIS_COLOURS = np.array(
    [[1.0, 0.2, 0.2], [0.2, 1.0, 1.0], [0.2, 1.0, 0.2], [1.0, 0.2, 1.0], [0.2, 0.2, 1.0], [1.0, 1.0, 0.2]],
    dtype=np.float32,
)

W, H = 512, 256
u = (np.arange(W) + 0.5) / W
v = (np.arange(H) + 0.5) / H
phi = (u[None, :] - 0.5) * 2 * np.pi  # atan2(x, -z)
theta = v[:, None] * np.pi
x = np.sin(theta) * np.sin(phi)
y = np.cos(theta) * np.ones_like(phi)
z = -np.sin(theta) * np.cos(phi)
d = np.stack([x, y, z], axis=-1)
axis = np.argmax(np.abs(d), axis=-1)
negative = np.take_along_axis(d, axis[..., None], axis=-1)[..., 0] < 0
image = AXIS_COLOURS[axis * 2 + negative]
out = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "assets", "hdri", "axes.exr")
mi.Bitmap(image).convert(component_format=mi.Struct.Type.Float16).write(out)
print(out)
