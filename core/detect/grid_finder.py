"""Find a rows x cols dot grid in a photo (Olsen & Hoover 2001, Sec. 4, and a faster, safer finder).

Two methods share one interface, :func:`find_grid` (grid size in, ordered dot centres out):

``method="paper"``  Olsen & Hoover's finder, kept as the reference: histogram equalisation, ONE
    threshold (keeping the brightest 10 % of the equalised image unless ``threshold`` or Otsu
    is asked for: the paper's GUI left it to the user), connected components, a size filter,
    region centroids, then the corner search of Sec. 4.2 with the line validation test of
    Sec. 4.3 (eqs. 1-3), O((r + c) n^5). Departures, documented at :func:`_paper_find`: the
    typos of eqs. (1)-(2) are corrected and the candidates are capped so that benchmarks end.

``method="production"`` (default)
    0. Scales: detection runs on a box-averaged copy (at most ``max_work_side_px`` wide; photos
       up to 1 MP at half size), then on finer copies while no grid is found. Refinement always
       reads the full-resolution pixels (only the grid's bounding box is converted).
    1. Candidates: the image is divided by its local mean (box window 1/6 of the image: removes
       uneven lighting) and thresholded at levels from strict to lenient, like maximally stable
       extremal regions; then by a 3x smaller window's mean (faint dots near the board's edge).
       At each level, connected components of dot size and compact shape whose contrast against
       their surround is significant (>= 8 noise sigmas x sqrt(area)) become candidates; a
       region holding one earlier candidate replaces it unless its contrast dropped (the dot
       grows to its full extent, not into the background), one holding several is a merge of
       neighbours and is dropped unless convex (the fragments of one dot). Regions touching the
       border are partial dots. Either polarity: ``auto`` starts with the target's and probes
       the other when its first level shows no grid. A partial lattice earns a second chance:
       smoothing at the dots' scale and normalising by the grey opening (the board under them).
    2. Lattice: seeds are parallelograms of four candidates of similar size whose area is a
       plausible fraction of the cell's (0.24 for the paper's tiles) and with no candidate at
       the cell's centre or edge midpoints (a two-cell "diagonal" seed); each seed grows over the
       integer lattice, predicting every free neighbouring position by a homography fitted to
       the nearby accepted dots (Gaussian weights in lattice distance: perspective and radial
       distortion) and accepting the candidate within a quarter of a cell along both lattice
       axes whose area matches. O(n log n) per lattice. The basis is then made canonical (the
       primitive directions crossing the fewest lattice lines).
    3. Decision: the requested grid must be the only rows x cols (or cols x rows) window fully
       populated. Lattice members outside it that look like the grid's dots (on the lattice to
       8 % of the spacing, same size, contrast, surround, and the same extents and marginal
       kurtosis in the rectified frame) make the answer ambiguous (reported, never guessed);
       others are clutter and dropped. Dots one step beyond a side of the grid (read in the
       rectified frame at full resolution after refinement) also make it ambiguous, but only
       dots like the grid's: dot-sized, dot-shaped, with board facing the grid and along the
       edge (dark wood beyond a sheet's edge, or a light floor beyond a dark tile, continue the
       level of the lattice position along the edge: :func:`core.detect.verify._continuing_side`).
       A lattice short of the grid (>= 80 % of its dots at an early level, >= 50 % once the
       levels run out: faint far dots next to a bright floor) is completed by reading the photo
       at full resolution at the missing positions predicted by its homography: each must hold
       a region with the lattice dots' extents and >= half their contrast, centred on the
       prediction; exactly one placement of the grid window must complete (two: ambiguous).
    4. Sub-pixel refinement, coarse to fine on a pyramid of 2x box averages of the photo on its
       linear scale (zero at black, not clipped): each dot's window is
       resampled (``cv2.remap``) on a regular grid of its RECTIFIED frame, the homography of its
       3 x 3 block of dots, so the samples are uniform over the floor; the centre is the
       centroid of ``(I - b) / L`` there (b: a robust plane through the board ring around the
       dot; L: the light across the dot, the board level times a smooth robust fit of the
       light's gradient over all dots, so that vignetting does not tilt the centroid), mapped
       back through the homography: the projection of the dot's world centre (a square's or
       a disc's: the homography removes the bias of region and ellipse centroids, < 1 px per
       the paper). Iterated,
       refitting the homographies. Where the dots are blurred past the window, and on the last
       iteration wherever the two disagree by > 0.1 px (shadows, lighting steps), the midpoints
       of the 50 % crossings of the rectified marginal profiles replace the centroid. The
       centres must settle (a fixed point: no dot moving > 1.5 px on the last iteration; up to
       three more fine iterations run while one does).
    5. Verification: the refinement must have settled (a grid off as a whole by a smooth
       error fits any model as well as the right one); every dot is compared with its
       neighbours' prediction (the homography of the other dots of its 3 x 3 block: follows
       distortion beyond kappa1 and sheets that are not flat). Where the noise those residuals show
       is above 0.02 px, the blocks are fitted through the photo's radial lens (one kappa1 about the image
       centre, found from the dots: a wide lens bends a block by up to 1.5 px, which the noise
       took for the dots'), kept where it lowers most dots' residuals to half or less; where
       misfits hide it, the misfits are sought through the lens the dots suggest and the lens
       again without them (``diagnostics.lens_kappa1``). The misfits are sought first at
       the limit's floor (``max_residual_px``, ``max_residual_frac`` of the spacing), each time
       leaving out the dot whose leaving out lets the others fit best (a misfit bends its eight
       neighbours' predictions, so the largest residual can be a good corner's), else the
       smallest set of at most 3 that does, a dot taken back once it fits; the photo's own noise
       then comes from the dots that fit (from every residual where more than a fifth miss the
       floor: a noisy photo). A dot off by more than ``topology_tolerance_frac`` (10 %) of the
       spacing puts the grid's identity in doubt and no grid is returned, unless it is one of at
       most one in eight such dots, each left out while its neighbours fit and closer to its
       lattice position than a third of the spacing (half a dot hidden): doubtful, its
       residual its std. Once dots are doubtful or missing, the others are refined again with
       those held at their neighbours' prediction (a dot read off bends its neighbours' sample
       grids). A dot off by
       more than twice the larger of ``max_residual_px`` and ``max_residual_frac`` of the
       spacing is restarted from the prediction and refined again (the refinement lost it); a
       dot off by more than the larger of those two and 5 noise sigmas is passed on flagged
       (``doubtful``, its residual as ``sigma_px``). All cells must keep one
       orientation; the dots' half-extents in the rectified frame must be the target's (half
       side or radius over each pitch: 0.21 x 0.28 of a cell for the paper's tiles, +-25 %),
       which rules out the board between dots, a lattice of every other dot and clutter; and
       the lattice must not go on past a side (step 3). Otherwise no grid is returned.
    6. A grid with holes (``max_missing`` > 0, off by default; the pipeline's default is 2):
       only once every scale and polarity found no whole grid, a partial lattice whose occupied
       extent is exactly rows x cols with at most ``max_missing`` positions empty is the grid
       when each empty position is cut (predicted within a dot size of the border or outside)
       or read as not a dot (hidden), every row and column keeps 2 dots and no second lattice
       as large is in view (:func:`core.detect.lattice._holed_grid`). It goes through steps 4-5
       with its missing dots held at the prediction and left out of every fit and test; the
       order uses their predicted positions; they come back as NaN rows (``missing``).

Grid order (both methods). ``points_px`` is row-major over (r, c), r in [0, rows), c in [0, cols):

* dot (0, 0) is the grid CORNER with the smallest u (the left-most corner, as in the paper;
  ties: smallest v);
* row 0 runs from (0, 0) along the grid edge holding ``cols`` dots, so c increases along it;
  when rows == cols, row 0 is the edge from (0, 0) whose direction (to the far corner) makes the
  smaller angle with the image +u axis (ties: the edge pointing up, i.e. smaller v);
* r increases along the other edge from (0, 0).

The ordering is deterministic but blind to the world: calibration resolves the remaining
symmetry (e.g. with the survey's ``position_hint_m``).

Pixels follow :mod:`core.geometry.conventions`: (0, 0) is the centre of the top-left pixel.

Modules (this one is the public face; the others are private to the finder):

* :mod:`.detection`: options, the answer, the grid order (:func:`canonical_grid_order`);
* :mod:`.candidates`: step 1 (the normalised image, dot candidates over threshold levels);
* :mod:`.lattice`: steps 2-3 (seeds, growth, the decision, lattice completion);
* :mod:`.refine`: step 4 (sub-pixel refinement in the rectified frame);
* :mod:`.verify`: step 5 and the extras of step 3 (neighbour fits, dots beyond the edges);
* :mod:`.production`: the driver over scales, polarities and levels, and the finish;
* :mod:`.paper`: Olsen & Hoover's finder;
* :mod:`.numerics`: robust statistics and batched homographies shared by all of them.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import TYPE_CHECKING

from ..io.images import load_image  # noqa: F401  (moved to core.io.images; kept importable here)
from .candidates import _to_gray
from .detection import (
    MAX_MISSING_LIMIT,
    METHODS,
    POLARITIES,
    THRESHOLD_METHODS,
    GridDetection,
    GridDiagnostics,
    GridFinderOptions,
    _check_size,
    _result,
    canonical_grid_order,
)
from .paper import _paper_find
from .production import _production_find

if TYPE_CHECKING:
    import numpy as np

__all__ = [
    "METHODS",
    "POLARITIES",
    "THRESHOLD_METHODS",
    "GridDetection",
    "GridDiagnostics",
    "GridFinderOptions",
    "canonical_grid_order",
    "find_grid",
    "load_image",
    "with_missing_hint",
]


# ============================================================================================
# find_grid
# ============================================================================================
def find_grid(
    image: np.ndarray, rows: int, cols: int, *, options: GridFinderOptions = GridFinderOptions()
) -> GridDetection:
    """Find the rows x cols dot grid in a photo.

    Args:
        image: (H, W) gray or (H, W, 3) BGR / (H, W, 4) BGRA array; uint8, uint16 or float
            (any range; NaN tolerated). Any size from 640 x 480 up to 24 MP and beyond.
        rows, cols: grid size in dots (>= 2 each; the paper's method needs >= 3).
        options: :class:`GridFinderOptions`.

    Returns:
        :class:`GridDetection`. A failure is an answer (``found=False`` with a ``reason``
        saying what to change), never an exception, whatever the image holds.

    Raises:
        InputError: rows/cols are not integers >= 2 (bad usage, not a bad photo).
    """
    t0 = time.perf_counter()
    rows, cols = _check_size(rows, cols)
    gray, why = _to_gray(image)
    if gray is None:
        return _result(False, rows, cols, None, None, why, t0, method=options.method)
    if options.method == "paper":
        return _paper_find(gray.full(), rows, cols, options, t0)
    return _production_find(gray, rows, cols, options, t0)


def with_missing_hint(image: np.ndarray, det: GridDetection, options: GridFinderOptions, allow: str) -> GridDetection:
    """``det`` (refused by :func:`find_grid` with ``options``), its reason saying how to take the grid
    when it lacks only a few dots that ``options.max_missing`` did not allow.

    The finder runs again allowing exactly the dots it lacked (at most ``MAX_MISSING_LIMIT``); only
    when that finds the grid does the reason grow, naming the dots and what to change (``allow``,
    e.g. ``"--max-missing {n}"``: ``{n}`` becomes the count). Any other answer is returned as it is
    (one more finder run on a photo refused with a few dots short, none otherwise).
    """
    if det.found or options.method != "production":
        return det
    need = det.rows * det.cols - det.diagnostics.n_dots_found
    if not (options.max_missing < need <= MAX_MISSING_LIMIT):
        return det
    again = find_grid(image, det.rows, det.cols, options=replace(options, max_missing=need))
    if not again.found:
        return det
    what = "dot" if need == 1 else "dots"
    hint = f"{again.diagnostics.missing_note}; to solve from the others allow {need} missing {what}: "
    return replace(det, reason=f"{det.reason}; {hint}{allow.format(n=need)}")
