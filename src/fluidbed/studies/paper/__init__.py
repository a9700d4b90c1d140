"""The paper study (``fluidbed validate paper``): the paper's pseudo-2-D bed against its Tables 2 and 3.

- :mod:`.reference`  the paper's numbers (Tables 1-3, the measuring height and size filter) and the
  study's settings; the paper's case is the embedded ``paper_pseudo2d.toml``
- :mod:`.study`      the driver :func:`validate_paper` and its tables (public API of fluidbed only)
- :mod:`.report`     ``README.md`` and ``results.json``
"""

from . import reference, report, study
from .reference import *  # noqa: F403 - the package's names are its modules' __all__
from .report import *  # noqa: F403
from .study import *  # noqa: F403

__all__ = [*study.__all__, *report.__all__, *reference.__all__]
