"""The one generator of synthetic ground truth (tests and benchmarks use nothing else).

Submodules, each owning one kind of data; every function takes an explicit
``numpy.random.Generator`` (or a seed) so runs are reproducible:

- :mod:`core.sim.synthetic.views`: cameras looking at dot grids, exact projections, pixel noise.
- :mod:`core.sim.synthetic.images`: rendered dot-grid photos with exact dot centres (grid finder).
- :mod:`core.sim.synthetic.network`: whole sites (placements laid with errors, cameras, observations).
- :mod:`core.sim.synthetic.survey_truth`: the truth of a planned survey (placements as laid, cameras as
  mounted) and its photos.
"""
from .views import (  # noqa: F401
    SyntheticView,
    add_pixel_noise,
    oblique_camera_looking_at,
    random_oblique_view,
    rng_from,
)
from .network import (  # noqa: F401,E402
    SyntheticNetwork,
    SyntheticPhoto,
    corridor_blocks,
    inject_knocked_tile,
    inject_relaid_photo,
    loop_blocks,
    simulated_site,
)
from .images import (  # noqa: F401,E402
    CONDITIONS as PHOTO_CONDITIONS,
    FloorScene,
    GridPhoto,
    PhotoConditions,
    degrade_image,
    dotted_grid_scene,
    grid_photo,
    pixels_to_floor_m,
    render_floor,
)
from .survey_truth import (  # noqa: F401,E402
    SurveyTruth,
    render_step_photo,
    survey_as_measured,
    survey_truth,
    true_placements,
)
