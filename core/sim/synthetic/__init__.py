"""The one generator of synthetic ground truth (tests and benchmarks use nothing else).

Submodules, each owning one kind of data; every function takes an explicit
``numpy.random.Generator`` (or a seed) so runs are reproducible:

- :mod:`core.sim.synthetic.views`: cameras looking at dot grids, exact projections, pixel noise.
- :mod:`core.sim.synthetic.images`: rendered dot-grid photos with exact dot centres (grid finder).
- :mod:`core.sim.synthetic.raster`: a second, independent renderer of such photos (forward
  projection through Brown-Conrady distortion, exact-area scan conversion, pillbox optics, shot
  noise, Bayer, sRGB, JPEG; curled sheets), so that finder accuracy is not measured on one
  renderer's habits only.
- :mod:`core.sim.synthetic.network`: whole sites (placements laid with errors, cameras, observations).
- :mod:`core.sim.synthetic.survey_truth`: the truth of a planned survey (placements as laid, cameras as
  mounted) and its photos.
- :mod:`core.sim.synthetic.holes`: such photos with dots missing (cut by the border, hidden by an occluder).
- :mod:`core.sim.synthetic.rigs`: multi-view surveys of a printed sheet: one camera and many photos,
  stereo rigs and boards moved by hand (Pedersini's MVSC / MVMC), lenses with a second radial term.
"""

from .holes import HoledPhoto, cut_dot_photo, occluded_photo
from .images import CONDITIONS as PHOTO_CONDITIONS
from .images import (
    FloorScene,
    GridPhoto,
    PhotoConditions,
    degrade_image,
    dotted_grid_scene,
    grid_photo,
    pixels_to_floor_m,
    render_floor,
)
from .network import (
    SyntheticNetwork,
    SyntheticPhoto,
    corridor_blocks,
    inject_knocked_tile,
    inject_relaid_photo,
    leapfrog_chain_site,
    loop_blocks,
    serpentine_blocks,
    simulated_site,
)
from .raster import RASTER_CONDITIONS, RasterConditions, RasterPhoto, raster_photo
from .rigs import BUMBLEBEE_LIKE, SONY_LIKE, Lens, RigPhoto, RigTruth, hand_held_views, sheet_grid, stereo_rig_views
from .survey_truth import (
    SurveyTruth,
    render_step_photo,
    survey_as_measured,
    survey_truth,
    true_placements,
)
from .views import (
    SyntheticView,
    add_pixel_noise,
    oblique_camera_looking_at,
    points_survey_dict,
    random_oblique_view,
    rng_from,
)

__all__ = [
    "PHOTO_CONDITIONS",
    "FloorScene",
    "GridPhoto",
    "PhotoConditions",
    "degrade_image",
    "dotted_grid_scene",
    "grid_photo",
    "pixels_to_floor_m",
    "render_floor",
    "RASTER_CONDITIONS",
    "RasterConditions",
    "RasterPhoto",
    "raster_photo",
    "HoledPhoto",
    "cut_dot_photo",
    "occluded_photo",
    "SyntheticNetwork",
    "SyntheticPhoto",
    "corridor_blocks",
    "inject_knocked_tile",
    "inject_relaid_photo",
    "leapfrog_chain_site",
    "loop_blocks",
    "serpentine_blocks",
    "simulated_site",
    "BUMBLEBEE_LIKE",
    "SONY_LIKE",
    "Lens",
    "RigPhoto",
    "RigTruth",
    "hand_held_views",
    "sheet_grid",
    "stereo_rig_views",
    "SurveyTruth",
    "render_step_photo",
    "survey_as_measured",
    "survey_truth",
    "true_placements",
    "SyntheticView",
    "add_pixel_noise",
    "oblique_camera_looking_at",
    "points_survey_dict",
    "random_oblique_view",
    "rng_from",
]
