"""Per-frame rendering of the synthetic players over a camera's static background.

Players are volumetric: every bone is a capsule (a cylinder with spherical ends, radius varying
along it), the head a sphere with a hair cap and a real face texture (:mod:`.faces`) on its
front, the racket a handle and an elliptical frame, the ball a sphere. Each primitive is
rasterised in its own bounding box with numpy: per pixel the distance to the projected axis
gives an anti-aliased coverage, a depth on the primitive's front surface and a shading term. A
shared z-buffer (primitives drawn far to near) makes players occlude each other correctly; the
net layer of :class:`~caltennis_data.synth.background.Background` is drawn *over* player
pixels that lie behind it. Soft shadows are cast on the ground along a fixed sun direction.

Sensor noise (Gaussian, sigma ~2 DN) is added from per-camera noise banks at random offsets.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from caltennis_data.geometry.camera import Camera
from caltennis_data.synth.background import Background
from caltennis_data.synth.faces import SKIN_TONES, FaceTexture
from caltennis_data.synth.skeleton import BodyShape, J

__all__ = ["PlayerStyle", "random_style", "FrameRenderer", "FaceBox", "SUN_DIRECTION"]

SUN_DIRECTION = np.array([0.35, 0.22, -1.0]) / np.linalg.norm([0.35, 0.22, -1.0])
_SHIRTS = (
    (220, 40, 40),
    (30, 60, 160),
    (240, 240, 240),
    (30, 30, 34),
    (250, 200, 40),
    (40, 150, 80),
    (120, 50, 160),
    (240, 120, 30),
    (90, 170, 220),
    (200, 60, 130),
)
_SHORTS = ((30, 30, 34), (240, 240, 240), (30, 50, 120), (110, 110, 116), (20, 80, 60))
_HAIR = ((30, 22, 18), (70, 45, 25), (120, 85, 45), (200, 160, 90), (15, 15, 15))
_LIGHT2D = np.array([-0.45, -0.89])


@dataclass(frozen=True)
class PlayerStyle:
    """Clothing, skin and face of one player (RGB 0-255)."""

    shirt: tuple[int, int, int]
    shorts: tuple[int, int, int]
    skin: tuple[int, int, int]
    hair: tuple[int, int, int]
    shoes: tuple[int, int, int]
    racket: tuple[int, int, int]
    face_index: int

    def to_dict(self) -> dict:
        return {
            "type": "caltennis.synth_player_style",
            **{k: list(v) if isinstance(v, tuple) else v for k, v in self.__dict__.items()},
        }


def random_style(rng: np.random.Generator, faces: tuple[FaceTexture, ...], used_faces: set[int]) -> PlayerStyle:
    """A random outfit and a face not used by another player of the session."""
    choices = [i for i in range(len(faces)) if i not in used_faces] or list(range(len(faces)))
    # the colour astronaut face first for the first player; the rest from LFW
    fi = 0 if 0 in choices and not used_faces else int(rng.choice(choices))
    used_faces.add(fi)
    skin = faces[fi].skin if faces else SKIN_TONES[int(rng.integers(len(SKIN_TONES)))]
    pick = lambda pal: tuple(int(v) for v in pal[int(rng.integers(len(pal)))])  # noqa: E731
    return PlayerStyle(
        shirt=pick(_SHIRTS),
        shorts=pick(_SHORTS),
        skin=tuple(skin),
        hair=pick(_HAIR),
        shoes=pick(((245, 245, 245), (40, 40, 44), (230, 230, 235))),
        racket=pick(((20, 20, 24), (200, 30, 30), (30, 80, 200), (240, 240, 240))),
        face_index=fi,
    )


@dataclass(frozen=True)
class FaceBox:
    """A face in one frame of one camera (pixels; origin at the top-left pixel's centre).

    Attributes:
        player: Player index.
        box: (x1, y1, x2, y2) of the face patch as drawn (before occlusion).
        size_px: max(x2 - x1, y2 - y1).
        frontal: Cosine between the face direction and the direction to the camera.
        visible: Fraction of the face patch's pixels not hidden by other things.
    """

    player: int
    box: tuple[float, float, float, float]
    size_px: float
    frontal: float
    visible: float

    def to_dict(self) -> dict:
        return {
            "player": self.player,
            "box": [round(v, 2) for v in self.box],
            "size_px": round(self.size_px, 2),
            "frontal": round(self.frontal, 4),
            "visible": round(self.visible, 4),
        }


# -- body model: bones as capsules --------------------------------------------------------------
def _capsules(j: np.ndarray, shape: BodyShape, st: PlayerStyle):
    """(a, b, ra, rb, colour, part) for every capsule of a body with joints ``j`` (24, 3)."""
    g = shape.girth
    sk, sh, so, sn = st.skin, st.shirt, st.shorts, st.shoes
    white = (238, 238, 236)
    caps = []
    for side in ("left", "right"):
        hip, knee, ank, toe = (j[J[f"{side}_{n}"]] for n in ("hip", "knee", "ankle", "foot"))
        sho, elb, wri, hand = (j[J[f"{side}_{n}"]] for n in ("shoulder", "elbow", "wrist", "hand"))
        mid_thigh = hip + 0.55 * (knee - hip)
        caps += [
            (hip, mid_thigh, 0.085 * g, 0.075 * g, so, "shorts"),
            (mid_thigh, knee, 0.066 * g, 0.052 * g, sk, "skin"),
            (knee, ank + 0.4 * (knee - ank), 0.052 * g, 0.045 * g, sk, "skin"),
            (ank + 0.4 * (knee - ank), ank, 0.045 * g, 0.037 * g, white, "sock"),
            (
                ank - np.array([0, 0, 0.03]) - 0.25 * (toe - ank),
                toe + 0.35 * (toe - ank) - np.array([0, 0, 0.0]),
                0.045,
                0.038,
                sn,
                "shoe",
            ),
            (sho, sho + 0.45 * (elb - sho), 0.062 * g, 0.055 * g, sh, "shirt"),
            (sho + 0.45 * (elb - sho), elb, 0.045 * g, 0.040 * g, sk, "skin"),
            (elb, wri, 0.040 * g, 0.030 * g, sk, "skin"),
            (wri, hand + 0.3 * (hand - wri), 0.032, 0.03, sk, "skin"),
        ]
    pel, sp3, neck, head = j[J["pelvis"]], j[J["spine3"]], j[J["neck"]], j[J["head"]]
    lh, rh, ls, rs = j[J["left_hip"]], j[J["right_hip"]], j[J["left_shoulder"]], j[J["right_shoulder"]]
    caps += [
        (lh, rh, 0.105 * g, 0.105 * g, so, "shorts"),
        (pel + 0.35 * (sp3 - pel), sp3, 0.13 * g, 0.14 * g, sh, "shirt"),
        (pel, pel + 0.35 * (sp3 - pel), 0.125 * g, 0.13 * g, sh, "shirt"),
        (sp3, neck - 0.35 * (neck - sp3), 0.145 * g, 0.125 * g, sh, "shirt"),
        (ls + 0.25 * (rs - ls), rs + 0.25 * (ls - rs), 0.10 * g, 0.10 * g, sh, "shirt"),
        (ls, rs, 0.07 * g, 0.07 * g, sh, "shirt"),
        (neck - 0.2 * (neck - sp3), head, 0.055 * g, 0.05 * g, sk, "skin"),
    ]
    return caps


def _head_geometry(j: np.ndarray, face_dir: np.ndarray, shape: BodyShape):
    up = j[J["head"]] - j[J["neck"]]
    up = up / np.linalg.norm(up)
    f = face_dir - np.dot(face_dir, up) * up
    f = f / max(np.linalg.norm(f), 1e-9)
    r = shape.head_radius
    centre = j[J["head"]] + up * 0.55 * r + f * 0.12 * r
    return centre, r, up, face_dir / np.linalg.norm(face_dir)


def _racket_capsules(grip: np.ndarray, head_c: np.ndarray, colour):
    rdir = head_c - grip
    rdir = rdir / np.linalg.norm(rdir)
    side = np.cross(rdir, [0.0, 0.0, 1.0])
    if np.linalg.norm(side) < 1e-3:
        side = np.array([1.0, 0, 0])
    side = side / np.linalg.norm(side)
    caps = [(grip - 0.04 * rdir, head_c - 0.17 * rdir, 0.016, 0.012, (24, 24, 24), "racket")]
    angs = np.linspace(0, 2 * np.pi, 13)
    ring = [head_c + 0.165 * np.cos(a) * rdir + 0.128 * np.sin(a) * side for a in angs]
    for a, b in zip(ring[:-1], ring[1:]):
        caps.append((a, b, 0.011, 0.011, colour, "racket"))
    return caps


class FrameRenderer:
    """Draws the players of one camera's frames over its static background.

    Args:
        camera: The true camera.
        background: Its static layers.
        shapes: Body shape per player.
        styles: Clothing/skin/face per player.
        faces: The face textures (indexed by ``PlayerStyle.face_index``).
        noise_sigma: Sensor noise standard deviation, 8-bit levels.
        seed: Seed of the noise banks.
    """

    def __init__(
        self, camera: Camera, background: Background, shapes, styles, faces, noise_sigma: float = 2.0, seed: int = 0
    ):
        self.camera = camera
        self.bg = background
        self.shapes = list(shapes)
        self.styles = list(styles)
        self.faces = faces
        comp = background.composite()
        self.base = np.clip(comp + 0.5, 0, 255).astype(np.uint8)
        self.base_f = comp
        self.H, self.W = camera.height, camera.width
        rng = np.random.default_rng([seed, 0xA015E])
        self.noise_banks = []
        if noise_sigma > 0:
            for _ in range(3):
                n = rng.normal(0, noise_sigma, (self.H + 16, self.W + 16, 3)).astype(np.float32)
                lum = np.clip(n, -255, 255)
                self.noise_banks.append(
                    (np.clip(lum, 0, 255).round().astype(np.uint8), np.clip(-lum, 0, 255).round().astype(np.uint8))
                )
        self._K = camera.K
        self._R = camera.R_w2c
        self._t = camera.t_w2c

    # -- projection ------------------------------------------------------------------------------
    def _proj(self, p: np.ndarray):
        pc = p @ self._R.T + self._t
        z = pc[..., 2]
        u = self._K[0, 0] * pc[..., 0] / z + self._K[0, 2]
        v = self._K[1, 1] * pc[..., 1] / z + self._K[1, 2]
        return u, v, z

    def render(
        self,
        joints: np.ndarray,
        face_dirs: np.ndarray,
        rackets: np.ndarray,
        ball: np.ndarray | None,
        rng: np.random.Generator,
        noise: bool = True,
        shadows: bool = True,
    ) -> tuple[np.ndarray, list[FaceBox]]:
        """One frame.

        Args:
            joints: (P, 24, 3) joints at the frame's session time, court frame.
            face_dirs: (P, 3) face directions.
            rackets: (P, 2, 3) racket grip and head centre.
            ball: (3,) ball centre or None / NaN.
            rng: Per-frame random generator (noise offsets).
            noise: Add sensor noise.
            shadows: Cast the players' shadows on the ground.

        Returns:
            (H, W, 3) uint8 RGB frame, and the faces seen in it.
        """
        prims, heads = self._primitives(joints, face_dirs, rackets, ball)
        if not prims:
            return self._finish(self.base.copy(), rng, noise), []
        items = self._project_primitives(prims)
        frame = self.base.copy()
        if shadows:
            self._shadows(frame, joints, rackets)
        face_boxes = []
        for win, members in _merge_boxes(_player_boxes(items), self.W, self.H):
            face_boxes += self._draw_window(frame, win, members, items, heads)
        return self._finish(frame, rng, noise), face_boxes

    def _primitives(self, joints, face_dirs, rackets, ball):
        """(primitives, heads) of a frame in the court frame: every player's capsules, head and hair
        spheres, and the ball. A primitive is ``("cap", player, a, b, ra, rb, colour)`` or
        ``("sph", player, centre, radius, colour, part)``; a head ``(player, centre, radius, up, face)``."""
        prims = []
        heads = []
        for p in range(len(joints)):
            jp = joints[p]
            st, sh = self.styles[p], self.shapes[p]
            caps = _capsules(jp, sh, st) + _racket_capsules(rackets[p, 0], rackets[p, 1], st.racket)
            for a, b, ra, rb, col, _part in caps:
                prims.append(("cap", p, a, b, ra, rb, col))
            hc, hr, up, fdir = _head_geometry(jp, face_dirs[p], sh)
            prims.append(("sph", p, hc, hr, st.skin, "head"))
            hair_c = hc - fdir * 0.16 * hr + up * 0.10 * hr
            prims.append(("sph", p, hair_c, hr * 1.0, st.hair, "hair"))
            heads.append((p, hc, hr, up, fdir))
        if ball is not None and np.all(np.isfinite(ball)):
            prims.append(("sph", -1, np.asarray(ball), 0.0335, (214, 230, 60), "ball"))
        return prims, heads

    def _project_primitives(self, prims: list) -> list:
        """The primitives in front of the camera, in pixels: ``(kind, player, end a, end b, colour,
        depth key[, part])``, each end ``(u, v, z, radius px, radius m)`` (end b None for a sphere)."""
        f = self._K[0, 0]
        pts = []
        for pr in prims:
            pts += [pr[2], pr[3]] if pr[0] == "cap" else [pr[2]]
        u, v, z = self._proj(np.asarray(pts))
        k = 0
        items = []
        for pr in prims:
            if pr[0] == "cap":
                ua, va, za, ub, vb, zb = u[k], v[k], z[k], u[k + 1], v[k + 1], z[k + 1]
                k += 2
                if za <= 0.3 or zb <= 0.3:
                    continue
                items.append(
                    (
                        "cap",
                        pr[1],
                        (ua, va, za, f * pr[4] / za, pr[4]),
                        (ub, vb, zb, f * pr[5] / zb, pr[5]),
                        pr[6],
                        (za + zb) / 2,
                    )
                )
            else:
                uc, vc, zc = u[k], v[k], z[k]
                k += 1
                if zc <= 0.3:
                    continue
                items.append(("sph", pr[1], (uc, vc, zc, f * pr[3] / zc, pr[3]), None, pr[4], zc, pr[5]))
        return items

    def _draw_window(self, frame, win, members: set, items: list, heads: list) -> list[FaceBox]:
        """Rasterise the players ``members`` (far to near, then their faces) in the window ``win``
        and composite them into ``frame``; returns the faces drawn."""
        x0, y0, x1, y1 = win
        h, w = y1 - y0, x1 - x0
        if h <= 0 or w <= 0:
            return []
        C = np.zeros((h, w, 3), np.float32)
        A = np.zeros((h, w), np.float32)
        Z = np.full((h, w), np.inf, np.float32)
        ID = np.full((h, w), -1, np.int32)
        its = sorted((it for it in items if it[1] in members), key=lambda it: -it[5])
        for n, it in enumerate(its):
            if it[0] == "cap":
                _raster_capsule(C, A, Z, ID, x0, y0, it[2], it[3], it[4], n)
            else:
                _raster_sphere(C, A, Z, ID, x0, y0, it[2], it[4], n)
        face_boxes = []
        for p, hc, hr, up, fdir in heads:
            if p in members:
                fb = self._draw_face(C, A, Z, ID, x0, y0, p, hc, hr, up, fdir)
                if fb is not None:
                    face_boxes.append(fb)
        self._composite(frame, C, A, Z, x0, y0)
        return face_boxes

    def _finish(self, frame: np.ndarray, rng: np.random.Generator, noise: bool) -> np.ndarray:
        if noise and self.noise_banks:
            pos, neg = self.noise_banks[int(rng.integers(len(self.noise_banks)))]
            dy, dx = int(rng.integers(0, 16)), int(rng.integers(0, 16))
            cv2.add(frame, pos[dy : dy + self.H, dx : dx + self.W], dst=frame)
            cv2.subtract(frame, neg[dy : dy + self.H, dx : dx + self.W], dst=frame)
        return frame

    def _composite(self, frame, C, A, Z, x0, y0):
        h, w = A.shape
        sl = (slice(y0, y0 + h), slice(x0, x0 + w))
        m = A > 0
        if not m.any():
            return
        a = A[..., None]
        under = frame[sl].astype(np.float32)
        out = under * (1 - a) + C  # C is premultiplied by coverage
        behind = m & (self.bg.net_depth[sl] < Z)
        if behind.any():  # the net is in front of the player: player over the bare ground, net over both
            na = self.bg.net_alpha[sl][..., None]
            ob = self.bg.ground[sl] * (1 - a) + C
            ob = ob * (1 - na) + self.bg.net_rgb[sl] * na
            out = np.where(behind[..., None], ob, out)
        out = np.where(m[..., None], out, under)
        frame[sl] = np.clip(out + 0.5, 0, 255).astype(np.uint8)

    def _shadows(self, frame, joints, rackets):
        """Soft shadows of every body capsule, cast on the ground along :data:`SUN_DIRECTION`."""
        s = SUN_DIRECTION
        segs = []
        f = self._K[0, 0]
        for p in range(len(joints)):
            caps = _capsules(joints[p], self.shapes[p], self.styles[p])
            pa = np.array([c[0] for c in caps])
            pb = np.array([c[1] for c in caps])
            radii = np.array([(c[2] + c[3]) / 2 for c in caps])
            ua, va, za = self._proj(pa + s * (pa[:, 2:3] / -s[2]))
            ub, vb, zb = self._proj(pb + s * (pb[:, 2:3] / -s[2]))
            ok = (za > 0.3) & (zb > 0.3)
            th = np.maximum(1, np.round(2 * radii * f / ((za + zb) / 2 + 1e-9)))
            segs.append(np.stack([ua, va, ub, vb, th], 1)[ok])
        for seg in segs:  # one window per player: players far apart do not make one huge mask
            self._shadow_window(frame, seg)

    def _shadow_window(self, frame, seg):
        seg = seg[np.all(np.isfinite(seg), 1) & (np.abs(seg[:, :4]) < 1e5).all(1)]
        if not len(seg):
            return
        pad = seg[:, 4].max() + 6
        x0 = int(max(0, np.floor(min(seg[:, 0].min(), seg[:, 2].min()) - pad)))
        y0 = int(max(0, np.floor(min(seg[:, 1].min(), seg[:, 3].min()) - pad)))
        x1 = int(min(self.W, np.ceil(max(seg[:, 0].max(), seg[:, 2].max()) + pad)))
        y1 = int(min(self.H, np.ceil(max(seg[:, 1].max(), seg[:, 3].max()) + pad)))
        if x1 <= x0 or y1 <= y0:
            return
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        for ua, va, ub, vb, th in seg:
            p1 = (int(round((ua - x0) * 4)), int(round((va - y0) * 4)))
            p2 = (int(round((ub - x0) * 4)), int(round((vb - y0) * 4)))
            cv2.line(mask, p1, p2, 255, int(th), cv2.LINE_AA, shift=2)
        m = cv2.GaussianBlur(mask, (0, 0), 1.2).astype(np.float32) / 255.0
        m *= self.bg.ground_mask[y0:y1, x0:x1]
        m *= 1.0 - self.bg.net_alpha[y0:y1, x0:x1]
        region = frame[y0:y1, x0:x1].astype(np.float32) * (1 - 0.42 * m[..., None])
        frame[y0:y1, x0:x1] = np.clip(region + 0.5, 0, 255).astype(np.uint8)

    def _draw_face(self, C, A, Z, ID, x0, y0, p, hc, hr, up, fdir):
        if not self.faces:
            return None
        cam_c = self.camera.centre
        to_cam = cam_c - hc
        dist = np.linalg.norm(to_cam)
        frontal = float(np.dot(fdir, to_cam / dist))
        if frontal < 0.25:
            return None
        tex = self.faces[self.styles[p].face_index]
        xaxis = np.cross(up, fdir)
        xaxis /= np.linalg.norm(xaxis)
        yaxis = np.cross(fdir, xaxis)  # up on the face
        Fc = hc + fdir * 0.62 * hr
        hw, hh = 0.80 * hr, 1.0 * hr
        corners = np.array(
            [
                Fc - hw * xaxis + hh * yaxis,
                Fc + hw * xaxis + hh * yaxis,
                Fc - hw * xaxis - hh * yaxis,
                Fc + hw * xaxis - hh * yaxis,
            ]
        )
        u, v, z = self._proj(corners)
        th, tw = tex.alpha.shape
        src = np.float32([[-0.5, -0.5], [tw - 0.5, -0.5], [-0.5, th - 0.5]])
        dst = np.float32([[u[0] - x0, v[0] - y0], [u[1] - x0, v[1] - y0], [u[2] - x0, v[2] - y0]])
        M = cv2.getAffineTransform(src, dst)
        h, w = A.shape
        fa = cv2.warpAffine(tex.alpha, M, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        if not (fa > 0.05).any():
            return None
        frgb = cv2.warpAffine(tex.rgb, M, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        # limit to the head sphere's disc
        uc, vc, zc = self._proj(hc[None])
        rp = self._K[0, 0] * hr / zc[0]
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        dd = np.hypot(xx + x0 - uc[0], yy + y0 - vc[0])
        disc = np.clip(rp - dd + 0.5, 0, 1)
        fade = float(np.clip((frontal - 0.25) / 0.25, 0, 1))
        a = fa * disc * fade
        zf = zc[0] - hr * 0.97
        sel = (a > 0.01) & (Z >= zf - 1e-4)
        total = float((a > 0.3).sum())
        # shading like the head
        nz = np.sqrt(np.clip(1 - (dd / max(rp, 1e-6)) ** 2, 0, 1))
        shade = (0.62 + 0.38 * nz)[..., None]
        col = frgb * shade
        aa = a[sel][:, None]
        C[sel] = C[sel] * (1 - aa) + col[sel] * aa
        visible = float(((a > 0.3) & sel).sum()) / total if total > 0 else 0.0
        # the box of the drawn face: the texture's footprint clipped to the head disc
        ys, xs = np.nonzero(a > 0.3)
        if len(xs) == 0:
            return None
        bx0, bx1 = float(xs.min() + x0 - 0.5), float(xs.max() + x0 + 0.5)
        by0, by1 = float(ys.min() + y0 - 0.5), float(ys.max() + y0 + 0.5)
        return FaceBox(
            player=p, box=(bx0, by0, bx1, by1), size_px=max(bx1 - bx0, by1 - by0), frontal=frontal, visible=visible
        )


def _player_boxes(items: list) -> dict:
    """Pixel bounding box ``[x0, y0, x1, y1]`` of each player's projected primitives (2 px margin)."""
    boxes = {}
    for it in items:
        pa = it[2]
        ext = [(pa[0], pa[1], pa[3])] + ([(it[3][0], it[3][1], it[3][3])] if it[0] == "cap" else [])
        for uu, vv, rr in ext:
            b = boxes.setdefault(it[1], [np.inf, np.inf, -np.inf, -np.inf])
            b[0], b[1] = min(b[0], uu - rr - 2), min(b[1], vv - rr - 2)
            b[2], b[3] = max(b[2], uu + rr + 2), max(b[3], vv + rr + 2)
    return boxes


def _merge_boxes(boxes: dict, W: int, H: int):
    wins = [([b[0], b[1], b[2], b[3]], {k}) for k, b in boxes.items()]
    merged = True
    while merged:
        merged = False
        for i in range(len(wins)):
            for k in range(i + 1, len(wins)):
                a, b = wins[i][0], wins[k][0]
                if a[0] <= b[2] and b[0] <= a[2] and a[1] <= b[3] and b[1] <= a[3]:
                    wins[i] = (
                        [min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])],
                        wins[i][1] | wins[k][1],
                    )
                    del wins[k]
                    merged = True
                    break
            if merged:
                break
    out = []
    for b, members in wins:
        x0, y0 = int(max(0, np.floor(b[0]))), int(max(0, np.floor(b[1])))
        x1, y1 = int(min(W, np.ceil(b[2]) + 1)), int(min(H, np.ceil(b[3]) + 1))
        out.append(((x0, y0, x1, y1), members))
    return out


def _window(x0, y0, shape, umin, umax, vmin, vmax):
    h, w = shape
    a0 = int(max(0, np.floor(umin) - x0))
    a1 = int(min(w, np.ceil(umax) - x0 + 1))
    b0 = int(max(0, np.floor(vmin) - y0))
    b1 = int(min(h, np.ceil(vmax) - y0 + 1))
    return a0, a1, b0, b1


def _put(C, A, Z, ID, sl, cov, depth, col, pid):
    Zs = Z[sl]
    upd = (cov > 0) & (depth < Zs)
    if not upd.any():
        return
    a = cov[upd][:, None]
    Cs, As, IDs = C[sl], A[sl], ID[sl]
    # C is premultiplied by coverage
    Cs[upd] = col[upd] * a + Cs[upd] * (1 - a)
    As[upd] = cov[upd] + As[upd] * (1 - cov[upd])
    solid = upd & (cov > 0.5)
    Zs[solid] = depth[solid]
    IDs[solid] = pid


def _raster_capsule(C, A, Z, ID, x0, y0, pa, pb, colour, pid):
    ua, va, za, ra, rwa = pa
    ub, vb, zb, rb, rwb = pb
    rmax = max(ra, rb) + 1
    a0, a1, b0, b1 = _window(
        x0, y0, A.shape, min(ua, ub) - rmax, max(ua, ub) + rmax, min(va, vb) - rmax, max(va, vb) + rmax
    )
    if a1 <= a0 or b1 <= b0:
        return
    px = np.arange(a0 + x0, a1 + x0, dtype=np.float32)[None, :] - np.float32(ua)  # (1, w) relative to A
    py = np.arange(b0 + y0, b1 + y0, dtype=np.float32)[:, None] - np.float32(va)  # (h, 1)
    dx, dy = np.float32(ub - ua), np.float32(vb - va)
    L2 = dx * dx + dy * dy
    if L2 > 1e-9:
        s = np.clip((px * (dx / L2)) + (py * (dy / L2)), 0, 1)
    else:
        s = np.zeros((b1 - b0, a1 - a0), np.float32)
    ex, ey = px - s * dx, py - s * dy
    d = np.sqrt(ex * ex + ey * ey)
    r = ra + s * (rb - ra)
    cov = np.clip(r - d + 0.5, 0, 1)
    if not (cov > 0).any():
        return
    rr = np.maximum(r, 1e-3)
    nz = np.sqrt(np.clip(1 - (d / rr) ** 2, 0, 1))
    depth = za + s * (zb - za) - (rwa + s * (rwb - rwa)) * nz
    lat = (ex * _LIGHT2D[0] + ey * _LIGHT2D[1]) / np.maximum(d, 1e-6) * np.sqrt(np.clip(1 - nz * nz, 0, 1))
    shade = 0.42 + 0.42 * nz + 0.22 * lat
    col = np.asarray(colour, np.float32)[None, None, :] * shade[..., None]
    _put(C, A, Z, ID, (slice(b0, b1), slice(a0, a1)), cov, depth, col, pid)


def _raster_sphere(C, A, Z, ID, x0, y0, pc, colour, pid):
    uc, vc, zc, rp, rw = pc
    rmax = rp + 1
    a0, a1, b0, b1 = _window(x0, y0, A.shape, uc - rmax, uc + rmax, vc - rmax, vc + rmax)
    if a1 <= a0 or b1 <= b0:
        return
    ex = np.arange(a0 + x0, a1 + x0, dtype=np.float32)[None, :] - np.float32(uc)
    ey = np.arange(b0 + y0, b1 + y0, dtype=np.float32)[:, None] - np.float32(vc)
    d = np.sqrt(ex * ex + ey * ey)
    cov = np.clip(rp - d + 0.5, 0, 1)
    if not (cov > 0).any():
        return
    nz = np.sqrt(np.clip(1 - (d / max(rp, 1e-3)) ** 2, 0, 1))
    depth = zc - rw * nz
    lat = (ex * _LIGHT2D[0] + ey * _LIGHT2D[1]) / np.maximum(d, 1e-6) * np.sqrt(np.clip(1 - nz * nz, 0, 1))
    shade = 0.45 + 0.4 * nz + 0.2 * lat
    col = np.asarray(colour, np.float32)[None, None, :] * shade[..., None]
    _put(C, A, Z, ID, (slice(b0, b1), slice(a0, a1)), cov, depth, col, pid)
