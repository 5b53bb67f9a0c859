"""Leapfrog deployment planning (Olsen & Hoover 2001, Sec. 1 Fig. 3 and Sec. 5).

The paper's procedure: fill the first camera's view with dominoes and take its photo; move
dominoes "from one side of the initial deployment to the other side" until the next camera's view
is filled; "the position of the domino deployed last in the previous leap was maintained,
becoming the domino first deployed in the current leap"; blank dominoes cover floor on the
boundary of a view and are swapped with dotted ones between photos, so every camera sees a
rectilinear dot grid "regardless of the amount of field-of-view overlap". This module automates
that and optimises it.

Model (all on the cell grid of :mod:`core.plan.layout`):

- **Per camera** (:func:`analyse_view`), each lattice dot is *full* (its whole square images
  inside the image shrunk by ``margin_px``, unoccluded, at least ``min_dot_px`` big), *seen* (some
  part of it may image within ``stray_margin_px`` of the image and is not fully hidden by walls)
  or neither. A photo is valid when the dotted tiles on the floor put dots on a rows x cols
  rectangle of full dots (>= 3 x 3) and on no other seen dot: the photo then shows *exactly* its
  grid (docs/file_format.md). Dots neither full nor seen are free: dotted tiles may lie there.
- **Grid candidates** (:func:`grid_candidates`): every rectangle of full dots with a covering by
  full dotted tiles whose overhang dots (odd sizes, or a shifted tiling) are not seen, scored by
  the image area its corners span (Tsai's accuracy grows with the spread of the points).
- **Tile graph** (:class:`TileGraph`): every tile anchor that fits the floor (inside the floor
  polygon, crossing no wall); edges join tiles that touch along an edge no wall closes. A chain of
  adjoining tiles ties each grid to the previous one.
- **Steps**: the floor state while photos are taken. Between consecutive steps at least one
  placement stays (the anchor); every newly laid tile touches, in the new step, a kept tile or one
  laid before it, so the whole deployment is one rigid chain of relative priors (``adjoins``).
  When a bridge is longer than the inventory allows, transit steps (no photo) leapfrog the tiles:
  the tile laid last stays and the others are laid ahead of it (the paper's leap). Blank or half
  tiles bridge through a view where dots would be stray; when blanks run out, the bridge is laid
  with dotted tiles in a transit step and the stray ones are lifted for the photo.
- **Order and reuse**: cameras are ordered along an open travelling-salesman path over their
  grids (walking distances through doorways), tiles already on the floor cost nothing to reuse, a
  camera that already sees a valid grid is photographed in the same step, and each camera's grid is
  chosen among the near-best candidates (``min_quality_ratio``) to minimise the tiles moved. With
  ``order="auto"`` both the path order and the site's order are planned and the better kept.
- **Shared blocks** (where views overlap): a step serves every camera it shows a complete grid,
  and one block of dotted tiles may show several cameras different sub-grids
  (:mod:`.blocks`). A beam search picks the blocks covering all cameras and their order so that
  consecutive blocks share tiles or lie close (:mod:`.cover`); the planner lays them with the
  transitions above. ``strategy="auto"`` plans the block sequences and the camera orders and keeps
  the plan moving fewest tiles, then carrying least; optionally an exact local search around the
  best block sequences (``PlanOptions.improve``, :mod:`.improve`) and, among different plans moving
  as few, the one whose predicted world error is lowest (``PlanOptions.tie_break``, :mod:`.extras`):
  both off by default.
- **Fixed cameras** (:mod:`.extras`): a camera that sees a complete grid in a further step takes an
  extra photo there (``<camera>.sNN``, one ``camera_id``, ``fixed_pose``), where that lowers the
  plan's predicted world error.
- **Big floors** (:mod:`.roi`): maps are built only over the cameras' windows and corridors between
  them, so cost follows what the cameras see, not the floor's area.

- **How good a plan can be** (:mod:`.bound`): a lower bound on the tile moves of any valid plan
  (the fewest placements a connected chain of grids can use), for the benchmark.

:func:`plan_site` returns a :class:`Plan`; :func:`validate_plan` checks every rule above from the
placements alone (used by the tests); :mod:`core.io.plan` writes plan.json and the survey skeleton.
"""

from .candidates import GridCandidate, grid_candidates
from .graph import TileGraph
from .options import PlanOptions
from .planner import plan_site
from .result import Plan, PlannedCamera, PlannedPhoto, PlanStep
from .validation import validate_plan
from .visibility import CameraView, analyse_view, classify_dots, joint_view

__all__ = [
    "CameraView",
    "GridCandidate",
    "Plan",
    "PlanOptions",
    "PlanStep",
    "PlannedCamera",
    "PlannedPhoto",
    "TileGraph",
    "analyse_view",
    "classify_dots",
    "grid_candidates",
    "joint_view",
    "plan_site",
    "validate_plan",
]
