"""What the net hides: lines of sight from a camera to the court that pass through the net.

A low camera sees the far court through the net mesh, where the lines are mostly not detectable;
the stages that predict where lines should be (:mod:`~.solve`, :mod:`~.subpixel`, :mod:`~.verify`)
leave such points out rather than count them as missing.
"""

from __future__ import annotations

import numpy as np

from caltennis_data.geometry.court import COURT, ITF, CourtModel

__all__ = ["behind_net"]


def behind_net(centre: np.ndarray, points: np.ndarray, court: CourtModel = COURT) -> np.ndarray:
    """(N,) bool: the line of sight from ``centre`` to each ground point passes through the net.

    Lines seen through the net mesh are mostly not detectable; they do not count as missing. The
    net is taken as its full width between the posts, up to the posts' height.
    """
    c = np.asarray(centre, float)
    p = np.asarray(points, float)
    cross = np.sign(p[:, 1]) * np.sign(c[1]) < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        s = c[1] / (c[1] - p[:, 1])
    q = c + (p - c) * s[:, None]
    return cross & (np.abs(q[:, 0]) <= court.x_net_post) & (q[:, 2] <= ITF["net_height_posts"])
