"""The compiled core, at the bottom of the package (docs/design.md §8).

- :mod:`absmc.compiled.layout`: the frame every compiled step shares and the owners'
  buffers, with named views (NumPy only);
- :mod:`absmc.compiled.pieces`: the one signature of a step's stages and how each is
  compiled; :mod:`absmc.compiled.frame`: the frame's stages;
- :mod:`absmc.compiled.compose`: a law's compiled form, a step's state and its stages in
  order (the laws', observers' and safety layer's stages live in their own files);
- :mod:`absmc.compiled.kernels`: the simulator's numba kernels (RK4 stages, forcing);
- :mod:`absmc.compiled.bridge`: the optional C++ extension ``absmc._native``;
- :mod:`absmc.compiled.step`: which path a controller's step takes, and its step function.

Nothing here imports from the layers above (controllers, observers, plants, the
simulator) at import; the modules with kernels import numba.
"""
