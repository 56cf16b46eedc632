"""The compiled core, at the bottom of the package (docs/design.md §8).

- :mod:`absmc.compiled.layout`: the one definition of the compiled state's buffers, with
  named views (NumPy only);
- :mod:`absmc.compiled.kernels`: the numba kernels (the laws, the NDO update, RK4 stages);
- :mod:`absmc.compiled.bridge`: the optional C++ extension ``absmc._native``;
- :mod:`absmc.compiled.step`: which path a controller's step takes, and its step function.

Nothing here imports from the layers above (controllers, observers, plants, the
simulator); ``kernels`` imports numba and is imported on first use only.
"""
