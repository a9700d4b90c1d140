"""Run output: :mod:`.frames` (``frames.h5``; :func:`fluidbed.io.frames.read_frames` reads a run back
as NumPy arrays or xarray Datasets), :mod:`.checkpoint` (atomic ``checkpoint.npz``), :mod:`.vtk`
(ParaView files, ``[output] vtk = true``) and :mod:`.run_folder` (the run folder: its file names, its
case, how far its run is and its cost: :class:`fluidbed.io.run_folder.RunFolder`). Nothing is imported
here, so that importing one module does not load the libraries of the others."""
