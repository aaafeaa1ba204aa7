"""Vorticity images of the plate flow: a diverging colour map and PNG encoding (Pillow).

`vorticity_image` colours an (nx, ny) vorticity field (blue clockwise, white zero,
red counter-clockwise, the plate dark grey) as an (ny, nx, 3) image with +y up;
`png_bytes` encodes it as an 8-bit RGB PNG with text chunks (the time, the colour
range).  Pillow is the one imaging import: light enough for the stand-alone plate FMU.
"""

from __future__ import annotations

import io
import math

import numpy as np
from PIL import Image, PngImagePlugin

from .config import PlateParameterError

#: Default colour range of vorticity images, in U/c.
DEFAULT_VORTICITY_RANGE = 5.0
# A diverging blue-white-red colour scale (ColorBrewer RdBu, reversed) at -1, -1/2, 0, 1/2, 1.
_DIVERGING = np.array([(5, 48, 97), (67, 147, 195), (247, 247, 247), (214, 96, 77),
                       (103, 0, 31)], dtype=float)
_SOLID_GREY = 40
#: zlib level of the PNGs: 3 is as fast as the former hand-written encoder (level 6, no row
#: filters) and its files are smaller; Pillow's default, 6, takes 2.5 times as long for 10 %
#: less (a 16-cells-per-chord image: 1.4 ms and 13.8 kB; 3.4 ms and 12.5 kB).
PNG_COMPRESS_LEVEL = 3


def vorticity_image(vorticity: np.ndarray, solid: np.ndarray,
                    limit: float = DEFAULT_VORTICITY_RANGE) -> np.ndarray:
    """An (ny, nx, 3) uint8 image of an (nx, ny) vorticity field, row 0 at the top."""
    if not (math.isfinite(limit) and limit > 0):
        raise PlateParameterError(f"vorticity colour range must be > 0, got {limit}")
    scaled = np.clip(np.nan_to_num(vorticity / limit), -1.0, 1.0)
    stops = np.linspace(-1.0, 1.0, len(_DIVERGING))
    rgb = np.stack([np.interp(scaled, stops, _DIVERGING[:, c]) for c in range(3)], axis=-1)
    rgb = np.rint(rgb).astype(np.uint8)
    rgb[solid] = _SOLID_GREY
    return np.ascontiguousarray(np.flip(rgb, axis=1).transpose(1, 0, 2))


def png_bytes(rgb: np.ndarray, text: dict[str, str] | None = None) -> bytes:
    """Encode an (h, w, 3) uint8 image as an 8-bit RGB PNG with optional ``tEXt`` chunks
    (latin-1 keys and values)."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"expected an (h, w, 3) uint8 image, got {rgb.dtype} {rgb.shape}")
    info = PngImagePlugin.PngInfo()
    for key, value in (text or {}).items():
        info.add_text(key, value)
    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb)).save(buffer, format="PNG", pnginfo=info,
                                                    compress_level=PNG_COMPRESS_LEVEL)
    return buffer.getvalue()
