"""Pictures of an episode: a text grid and an RGB belief heatmap with the helicopter's path."""

from __future__ import annotations

import numpy as np

_SHADES = " .:-=+o#%@"  # belief 0 .. the belief's maximum; no letter the marks use
MARKS = {"H": "helicopter", "L": "leak", "D": "declared", "C": "declared = leak (correct report)"}
_CELL = 32
# Anchors of a perceptually ordered colour map (viridis), interpolated linearly.
_VIRIDIS = np.array(
    [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], np.float64
)


def render_ansi(
    belief: np.ndarray,
    heli: tuple[int, int],
    leak: tuple[int, int] | None,
    declared: tuple[int, int] | None,
) -> str:
    """Text grid of the belief, the helicopter and, at the end, the leak and declared cell.

    ``H`` helicopter, ``L`` leak, ``D`` declared cell, ``C`` declared cell that is the leak,
    else a shade from `` `` (belief 0) to ``@`` (the belief's maximum, printed in the legend
    under the grid with every mark's meaning).
    """
    top = belief.max()
    lines = []
    for y in range(belief.shape[0]):
        row = []
        for x in range(belief.shape[1]):
            shade = _SHADES[min(int(belief[y, x] / top * (len(_SHADES) - 1)), len(_SHADES) - 1)]
            mark = "H" if (y, x) == tuple(heli) else shade
            if leak is not None and (y, x) == tuple(leak):
                mark = "L"
            if declared is not None and (y, x) == tuple(declared):
                mark = "D" if mark != "L" else "C"
            row.append(mark)
        lines.append("|" + " ".join(row) + "|")
    border = "+" + "-" * (2 * belief.shape[1] - 1) + "+"
    legend = (f"shades '{_SHADES}' = leak belief 0 .. {top:.3f} (its maximum); "
              + ", ".join(f"{k} {v}" for k, v in MARKS.items()))
    return "\n".join([border, *lines, border, legend]) + "\n"


def _colour(values: np.ndarray) -> np.ndarray:
    pos = np.clip(values, 0.0, 1.0) * (len(_VIRIDIS) - 1)
    low = np.minimum(pos.astype(int), len(_VIRIDIS) - 2)
    frac = (pos - low)[..., None]
    return (_VIRIDIS[low] * (1 - frac) + _VIRIDIS[low + 1] * frac).astype(np.uint8)


def _frame(img: np.ndarray, cell: tuple[int, int], colour: tuple[int, int, int], width: int) -> None:
    y0, x0 = cell[0] * _CELL, cell[1] * _CELL
    img[y0 : y0 + width, x0 : x0 + _CELL] = colour
    img[y0 + _CELL - width : y0 + _CELL, x0 : x0 + _CELL] = colour
    img[y0 : y0 + _CELL, x0 : x0 + width] = colour
    img[y0 : y0 + _CELL, x0 + _CELL - width : x0 + _CELL] = colour


def render_rgb(
    belief: np.ndarray,
    path: list[tuple[int, int]],
    leak: tuple[int, int] | None,
    declared: tuple[int, int] | None,
) -> np.ndarray:
    """Belief heatmap with the helicopter's path: uint8 (rows*32, cols*32, 3).

    The belief is scaled to its maximum; the path is a white line through cell centres, the
    helicopter a white square, the leak framed red and the declared cell framed white once
    the episode has ended.
    """
    rows, cols = belief.shape
    shade = _colour(belief / belief.max())
    img = np.repeat(np.repeat(shade, _CELL, axis=0), _CELL, axis=1)
    centres = [(y * _CELL + _CELL // 2, x * _CELL + _CELL // 2) for y, x in path]
    for (y0, x0), (y1, x1) in zip(centres, centres[1:], strict=False):
        n = max(abs(y1 - y0), abs(x1 - x0)) + 1
        ys = np.linspace(y0, y1, n).round().astype(int)
        xs = np.linspace(x0, x1, n).round().astype(int)
        img[ys, xs] = 255
    hy, hx = centres[-1]
    img[hy - 4 : hy + 5, hx - 4 : hx + 5] = 255
    if declared is not None:
        _frame(img, declared, (255, 255, 255), 2)
    if leak is not None:
        _frame(img, leak, (220, 30, 30), 4)
    return img
