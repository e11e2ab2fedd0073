"""A small side and top view of the arm, drawn in braille dots from the points the engine computed.

The engine gives the base, shoulder, elbow, wrist and fingertip positions
(forward kinematics lives in console.arm.kinematics); this widget only
projects them onto two planes and draws lines between them. The side view is
the vertical plane through the base's heading, so the arm is never drawn
edge-on, and the table is the bottom line.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from textual.content import Content
from textual.widget import Widget

Point = tuple[float, float]

# Dot bit of each (dx, dy) position inside a braille cell (2 dots wide, 4 tall).
_DOT_BITS = {(0, 0): 0x01, (0, 1): 0x02, (0, 2): 0x04, (1, 0): 0x08,
             (1, 1): 0x10, (1, 2): 0x20, (0, 3): 0x40, (1, 3): 0x80}


class BrailleCanvas:
    """A grid of braille cells; dots are close to square, so one scale serves both axes."""

    def __init__(self, columns: int, rows: int) -> None:
        self.columns, self.rows = max(1, columns), max(1, rows)
        self.bits = [[0] * self.columns for _ in range(self.rows)]

    @property
    def dot_size(self) -> tuple[int, int]:
        return self.columns * 2, self.rows * 4

    def dot(self, x: int, y: int) -> None:
        if 0 <= x < self.columns * 2 and 0 <= y < self.rows * 4:
            self.bits[y // 4][x // 2] |= _DOT_BITS[(x % 2, y % 4)]

    def line(self, a: Point, b: Point) -> None:
        steps = max(1, int(max(abs(b[0] - a[0]), abs(b[1] - a[1]))))
        for i in range(steps + 1):
            t = i / steps
            self.dot(round(a[0] + (b[0] - a[0]) * t), round(a[1] + (b[1] - a[1]) * t))

    def text_rows(self) -> list[str]:
        return ["".join(chr(0x2800 + bits) for bits in row) for row in self.bits]


def _fit(points: Sequence[Point], bounds: tuple[float, float, float, float], canvas: BrailleCanvas) -> list[Point]:
    """Map world points (mm) into canvas dots, y up, keeping the aspect ratio."""
    x0, x1, y0, y1 = bounds
    width, height = canvas.dot_size
    scale = min((width - 1) / (x1 - x0), (height - 1) / (y1 - y0))
    return [((x - x0) * scale, (height - 1) - (y - y0) * scale) for x, y in points]


def side_view(points3d: Sequence[Sequence[float]], heading_deg: float, reach: float,
              columns: int, rows: int) -> list[str]:
    """The arm in its own vertical plane: horizontal = distance along the base heading, vertical = z."""
    canvas = BrailleCanvas(columns, rows)
    ux, uy = math.cos(math.radians(heading_deg)), math.sin(math.radians(heading_deg))
    flat = [(p[0] * ux + p[1] * uy, p[2]) for p in points3d]
    bounds = (-0.15 * reach, reach, 0.0, reach)
    dots = _fit([*flat, (bounds[0], 0.0), (bounds[1], 0.0)], bounds, canvas)
    canvas.line(dots[-2], dots[-1])  # the table
    for a, b in zip(dots[:-3], dots[1:-2]):
        canvas.line(a, b)
    return canvas.text_rows()


def top_view(points3d: Sequence[Sequence[float]], reach: float, columns: int, rows: int) -> list[str]:
    """The arm seen from above, base at the centre, +x to the right, +y up."""
    canvas = BrailleCanvas(columns, rows)
    flat = [(p[0], p[1]) for p in points3d]
    bounds = (-reach, reach, -reach, reach)
    dots = _fit([*flat, (0.0, 0.0)], bounds, canvas)
    # the circle the fingertip can reach, as a faint ring of dots
    for k in range(48):
        angle = 2 * math.pi * k / 48
        ring = _fit([(reach * math.cos(angle), reach * math.sin(angle))], bounds, canvas)[0]
        canvas.dot(round(ring[0]), round(ring[1]))
    for a, b in zip(dots[:-2], dots[1:-1]):
        canvas.line(a, b)
    return canvas.text_rows()


class ArmView(Widget):
    """Side view on the left, top view on the right. ``state.points`` are (x, y, z) mm, base first."""

    DEFAULT_CSS = """
    ArmView { height: auto; }
    """

    def __init__(self, reach_mm: float, *, id: str | None = "arm-view") -> None:
        super().__init__(id=id, classes="panel")
        self.border_title = "Arm  side · top"
        self.reach = reach_mm
        self.state: Any = None
        self._drawn: tuple = ()

    def show(self, state: Any) -> None:
        """Redraw only when the arm moved (the points are the whole picture)."""
        points = tuple(getattr(state, "points", ()) or ())
        if self.state is None or points != self._drawn:
            self.state, self._drawn = state, points
            self.refresh()

    def render(self) -> Content:
        points = self._drawn
        if not points:
            return Content.from_markup("[$arm-muted]no arm drawing yet[/]")
        width, height = self.content_size.width, self.content_size.height
        half = max(1, (width - 1) // 2)
        side = side_view(points, self.state.joints[0], self.reach, half, height)
        top = top_view(points, self.reach, width - half - 1, height)
        rows = [f"{s} {t}" for s, t in zip(side, top)]
        return Content.from_markup("[$arm-target]" + "\n".join(rows) + "[/]")
