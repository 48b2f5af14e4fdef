"""perceptlab: rebuild five robot-perception papers as executable notebooks.

The package is organised as the shared core (``geometry``, ``metrics``, ``train``,
``weighting``, ``profiling``, ``parallel``, ``report``, ``compare``, ``sim``) and one
sub-package per paper (``fidelity``, ``camera_pose``, ``person``, ``warehouse``,
``pedestrians``).
A paper package uses the shared modules, never another paper package.
"""

__version__ = "0.1.0"
