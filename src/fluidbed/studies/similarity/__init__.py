"""The similarity study (``fluidbed validate similarity``): one small bed at K = 1, 2, 4 with both methods.

- ``slab.toml``, ``umf_box.toml``  the study's cases (package data): the real bed, and the U_mf
  criterion's larger box
- :mod:`.cases`   the cases as bed views (:data:`REAL_BED`, :data:`UMF_BED`), :func:`similarity_case`,
  and the study's settings (tolerances, velocities, windows)
- :mod:`.runs`    the simulations of one (K, method): packed bed, packed branch, fluidized run, branches
- :mod:`.study`   the driver :func:`validate_similarity`, the ratios to K = 1 and the cost fits
- :mod:`.report`  ``README.md``, ``timing.md``, ``results.json``; :mod:`.figure` ``similarity.png``

It uses fluidbed's public API only: the block averages of :mod:`fluidbed.analysis.averages`, the fits
of :mod:`fluidbed.analysis.fits`, the cost model of :mod:`fluidbed.cost`, the machine of
:mod:`fluidbed.machine`, and the paper's bed from :mod:`fluidbed.studies.paper`.
"""

from . import cases, report, runs, study
from .cases import *  # noqa: F403 - the package's names are its modules' __all__
from .report import *  # noqa: F403
from .runs import *  # noqa: F403
from .study import *  # noqa: F403

__all__ = [*study.__all__, *report.__all__, *runs.__all__, *cases.__all__]
