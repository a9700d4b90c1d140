"""The studies built on fluidbed: each a package with its cases, its driver and its report.

- :mod:`.paper`       ``fluidbed validate paper``: the paper's pseudo-2-D bed against its Tables 2 and 3
  (the paper's numbers live here, and nowhere in the library)
- :mod:`.similarity`  ``fluidbed validate similarity``: a small bed at K = 1, 2, 4, its pressure drop,
  U_mf and cost against K = 1
- :mod:`.formatting`  number formats shared by their Markdown reports

A study uses the library's public API only (cases, :func:`fluidbed.similarity.scale`, the runner and the
run folder, :mod:`fluidbed.analysis`, :mod:`fluidbed.cost`, :mod:`fluidbed.machine`), like the studies
outside the package in ``examples/validation/<study>/``; nothing in the library imports a study except
the command line (``fluidbed validate``, and ``fluidbed analyze``'s reference table for the paper's case).
"""
