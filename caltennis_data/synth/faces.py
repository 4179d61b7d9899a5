"""Real face images for the synthetic players' heads (from scikit-image's bundled data).

Two sources ship inside scikit-image, so no download is needed:

* ``skimage.data.astronaut()``: a 512x512 colour portrait (public domain, NASA); its face
  region is cropped.
* ``skimage.data.lfw_subset()``: 200 grayscale 25x25 crops of which the first 100 are faces
  (Labeled Faces in the Wild); they are tinted with a skin tone.

Each texture is an RGB image plus a feathered elliptical alpha mask; the renderer maps it onto
the front of the head (see :mod:`caltennis_data.synth.render`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from caltennis_data._optional import require_package

__all__ = ["FaceTexture", "face_textures", "SKIN_TONES"]

#: RGB skin tones (0-255) used to tint grayscale faces and draw arms and legs.
SKIN_TONES = ((236, 196, 166), (222, 170, 130), (190, 136, 98), (150, 100, 70), (104, 70, 50))

_TEX_W, _TEX_H = 64, 80


@dataclass(frozen=True)
class FaceTexture:
    """A face image and its alpha mask.

    Attributes:
        rgb: (H, W, 3) float32, 0-255.
        alpha: (H, W) float32 in [0, 1]; 1 on the face, feathered to 0 at an ellipse's edge.
        source: ``"astronaut"`` or ``"lfw:<index>"``.
        skin: The skin tone (RGB) that matches the face, for the neck, arms and legs.
    """

    rgb: np.ndarray
    alpha: np.ndarray
    source: str
    skin: tuple[int, int, int]


def _ellipse_alpha(h: int, w: int, feather: float = 0.12) -> np.ndarray:
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    r = np.hypot((xx - (w - 1) / 2) / (w / 2), (yy - (h - 1) / 2) / (h / 2))
    return np.clip((1 - r) / feather, 0, 1).astype(np.float32)


@lru_cache(maxsize=1)
def face_textures() -> tuple[FaceTexture, ...]:
    """All face textures: the astronaut first, then the 100 LFW faces (tinted by skin tone)."""
    data = require_package("skimage.data", "synth", pip_name="scikit-image", purpose="synthetic faces")
    import cv2

    out = []
    astro = data.astronaut()
    crop = astro[48:196, 158:292].astype(np.float32)  # hairline to chin, ear to ear
    rgb = cv2.resize(crop, (_TEX_W, _TEX_H), interpolation=cv2.INTER_AREA)
    out.append(FaceTexture(rgb, _ellipse_alpha(_TEX_H, _TEX_W), "astronaut", SKIN_TONES[0]))
    lfw = data.lfw_subset()[:100]
    for i, g in enumerate(lfw):
        tone = np.asarray(SKIN_TONES[i % len(SKIN_TONES)], np.float32)
        # LFW crops are tight (brows to chin): pad a forehead band of the face's own skin
        g = g.astype(np.float32)
        big = cv2.resize(g, (_TEX_W, int(_TEX_H * 0.82)), interpolation=cv2.INTER_CUBIC)
        top = np.full((_TEX_H - big.shape[0], _TEX_W), float(np.median(g[:4])), np.float32)
        full = np.concatenate([top, big], 0)
        full = np.clip(full / max(float(np.percentile(full, 75)), 1e-3), 0, 1.6)
        rgb = np.clip(full[..., None] * tone * 0.95, 0, 255).astype(np.float32)
        out.append(FaceTexture(rgb, _ellipse_alpha(_TEX_H, _TEX_W), f"lfw:{i}", tuple(int(v) for v in tone)))
    return tuple(out)
