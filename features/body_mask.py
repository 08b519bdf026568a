"""The camera's own vehicle in view: the cells at the bottom of the frame that do not move with the world.

Many dashcams see their car's bonnet (or a dashboard, a wiper at rest) at the bottom of every
frame. It stays put while the road beside it moves, so the road sweep
(:mod:`pairvo.features.road_photometric`), which compares frame 0's road patch with frame 1 warped
by the road plane, reads its static texture and its sharp edge as road that did not move. On the
real KITTI 06 clip with a static bonnet pasted over its bottom (derived) the shipped ``all`` model
drifts 4.0 % instead of 1.0 % (mean over the feature stage's seeds 0-3; ``features/README.md``,
"The vehicle's own body in view").

Per pair, each cell of a grid laid flush with the bottom edge over the frame's lower half
(:data:`CELL` × f wide, so the same at any image size) is *static* where its blurred texture
correlates with the same pixels of the other frame (ZNCC ≥ :data:`STATIC_ZNCC`). A pair is
*moving* where at least :data:`MOVING_SHARE` of the textured cells 50-75 % down the frame are not
static; only moving pairs judge (a car that stands sees its whole view static). A cell is body where it was static in
at least :data:`BODY_SHARE` of the moving pairs, among the last :data:`WINDOW` pairs, in which it
was textured (at least :data:`MIN_MOVING` of them). The body is the cells joined to the bottom
edge through body cells below them; its height per column is the median of :data:`EDGE_COLUMNS`
columns', and it must span at least :data:`MIN_WIDTH` of the bottom edge. Causal and image-only:
the state is the last :data:`WINDOW` pairs' alone, so a stream and a chunked batch job (warmed on
the frames before its chunk) see the same mask.
"""

from __future__ import annotations

from collections import deque

import cv2
import numpy as np

#: grid cell size × f (pixels = CELL · f): 14 px at KITTI's half size
CELL = 0.04
#: band-pass of the texture the cells compare: a blur of BLUR × f less the cell's own mean
BLUR = 0.003
#: a cell is textured where its band-passed standard deviation (grey levels) is at least this
#: (sensor noise alone gives well under 1 after the blur)
TEXTURE = 2.0
#: a cell is static in a pair where its texture correlates with the same pixels of the other frame
STATIC_ZNCC = 0.9
#: a pair is moving where at least this share of the textured cells 50-75 % down the frame is not static
MOVING_SHARE = 0.6
WINDOW = 20  # pairs of history
MIN_MOVING = 4  # moving pairs in the window before any cell is judged
BODY_SHARE = 0.8  # share of a cell's textured moving pairs in which it was static
#: the body is looked for in the bottom half of the frame only (a bonnet, a dashboard)
LOWEST_TOP = 0.5
#: and spans at least this share of the bottom edge: a lane line or a kerb running along the flow
#: keeps its value under it too, but in a cell or two, not across the frame
MIN_WIDTH = 0.3
#: the body's height per column is the median over this many columns of cells (odd)
EDGE_COLUMNS = 5


def _grid(shape: tuple[int, int], f: float) -> tuple[int, int]:
    """(cell size px, rows of cells) of the grid over the lower half of frames of ``shape`` (H, W)."""
    cell = max(4, int(round(CELL * f)))
    return cell, int(np.ceil((shape[0] // cell) * LOWEST_TOP))


def _frame_cells(image: np.ndarray, f: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One frame's blurred grid rows (rows·cell, w·cell) float32, their cell means and variances (rows, w)."""
    cell, rows = _grid(image.shape, f)
    H, W = image.shape
    w = W // cell
    crop = image[H - rows * cell :, : w * cell]  # whole cells, flush with the bottom edge
    fine = cv2.GaussianBlur(crop.astype(np.float32), (0, 0), max(0.5, BLUR * f))
    mean = cv2.resize(fine, (w, rows), interpolation=cv2.INTER_AREA)
    var = cv2.resize(cv2.multiply(fine, fine), (w, rows), interpolation=cv2.INTER_AREA) - mean * mean
    return fine, mean, var


def _pair_cells(c0: tuple, c1: tuple) -> tuple[np.ndarray, np.ndarray]:
    """(textured, static) of two frames' :func:`_frame_cells`."""
    (a0, m0, v0), (a1, m1, v1) = c0, c1
    h, w = m0.shape
    cov = cv2.resize(cv2.multiply(a0, a1), (w, h), interpolation=cv2.INTER_AREA) - m0 * m1
    textured = (v0 >= TEXTURE**2) & (v1 >= TEXTURE**2)
    with np.errstate(invalid="ignore", divide="ignore"):
        zncc = cov / np.sqrt(np.maximum(v0 * v1, 1e-12))
    return textured, textured & (zncc >= STATIC_ZNCC)


def static_cells(img0: np.ndarray, img1: np.ndarray, f: float) -> tuple[np.ndarray, np.ndarray]:
    """Per cell (h, w) of the grid laid flush with the bottom edge over the frame's lower half (where
    a body is looked for): ``textured`` (both frames' blurred std ≥ :data:`TEXTURE`) and ``static``
    (textured, and ZNCC of the same pixels ≥ :data:`STATIC_ZNCC`). ``img0``, ``img1`` (H, W) uint8
    grey frames of one camera; ``f`` its focal length in px."""
    return _pair_cells(_frame_cells(img0, f), _frame_cells(img1, f))


def is_moving(textured: np.ndarray, static: np.ndarray) -> bool:
    """Whether a pair's cells (h, w) show the world moving: at least :data:`MOVING_SHARE` of the
    textured cells of the grid's upper half (50-75 % down the frame), rows a bonnet leaves alone,
    not static. Judged without the body found so far, so a mask's state is the last WINDOW pairs'
    alone (what a batch chunk is warmed on). The real KITTI clips leave 66-85 % of those cells not
    static, with a bonnet over their bottom 13.5 % the same; a nearly standing render's road 19-49 %."""
    judge = textured[: textured.shape[0] // 2]
    return bool(judge.any()) and float(np.mean(~static[: len(judge)][judge])) >= MOVING_SHARE


class BodyMask:
    """The causal body estimate of one camera's sequence: ``push`` each consecutive pair of raw
    frames, read :meth:`first_rows` for the mask after it."""

    def __init__(self, f: float):
        self.f = float(f)
        self.history: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=WINDOW)  # moving pairs: (textured, static)
        self.pairs: deque[bool] = deque(maxlen=WINDOW)  # whether each of the last pairs was moving
        self.heights: np.ndarray | None = None  # (w,) the body's height per column of cells
        self.shape: tuple[int, int] | None = None  # the frames' (H, W)
        self._last: tuple[np.ndarray, tuple] | None = None  # the last frame and its cells
        self._counts: tuple[np.ndarray, np.ndarray] | None = None  # the history's textured / static sums

    def push(self, img0: np.ndarray | None, img1: np.ndarray | None) -> None:
        """Add the pair of frames (H, W) uint8 (None, or frames of another size: the pair is skipped)."""
        if img0 is None or img1 is None or img0.shape != img1.shape or img0.ndim != 2:
            return
        c0 = self._last[1] if self._last is not None and self._last[0] is img0 else _frame_cells(img0, self.f)
        c1 = _frame_cells(img1, self.f)
        self._last = (img1, c1)  # the next pair's first frame (the same array in a stream)
        textured, static = _pair_cells(c0, c1)
        if self.history and self.history[-1][0].shape != textured.shape:
            return  # not the sequence's size (a reader passes such frames as None anyway)
        self.shape = img0.shape
        moving = is_moving(textured, static)
        if self._counts is None:
            self._counts = (np.zeros(textured.shape, np.int64), np.zeros(textured.shape, np.int64))
        changed = moving
        if len(self.pairs) == WINDOW and self.pairs[0]:
            old_t, old_s = self.history.popleft()  # the window's oldest pair leaves; it was a moving one
            self._counts[0][:] -= old_t
            self._counts[1][:] -= old_s
            changed = True
        self.pairs.append(moving)
        if moving:
            self.history.append((textured, static))
            self._counts[0][:] += textured
            self._counts[1][:] += static
        if changed:  # else the moving pairs are those of the last push
            self.heights = self._heights()

    def _heights(self) -> np.ndarray | None:
        if len(self.history) < MIN_MOVING or self._counts is None:
            return None
        textured, static = self._counts
        cand = (textured >= MIN_MOVING) & (static >= BODY_SHARE * np.maximum(textured, 1))
        # per column: the body cells joined to the bottom edge (a run upward from the last row)
        heights = np.cumprod(cand[::-1], axis=0).sum(0)
        # a body's edge is smooth across the frame: a column or two reaching higher than their
        # neighbours is a kerb or a lane line running along the flow (it keeps its value too)
        k = EDGE_COLUMNS // 2
        padded = np.concatenate([np.repeat(heights[:1], k), heights, np.repeat(heights[-1:], k)])
        w = len(heights)
        heights = np.sort(np.stack([padded[i : i + w] for i in range(EDGE_COLUMNS)]), axis=0)[EDGE_COLUMNS // 2]
        return heights if np.mean(heights > 0) >= MIN_WIDTH else None

    def first_rows(self) -> np.ndarray | None:
        """(W,) int: per pixel column, the first image row of the body with one cell of margin above
        it (the boundary cell mixes body and road); H where a column has none. None: no body."""
        if self.heights is None or self.shape is None:
            return None
        H, W = self.shape
        cell = _grid(self.shape, self.f)[0]
        top = H - (self.heights + 1) * cell  # the body's top cell, and one above it
        cols = np.where(self.heights > 0, np.maximum(top, 0), H)
        out = np.full(W, H, np.int64)
        out[: len(cols) * cell] = np.repeat(cols, cell)
        out[len(cols) * cell :] = cols[-1]  # the last partial column follows its neighbour
        return out
