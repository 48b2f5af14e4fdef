"""Paper-agnostic latency, parameter and FLOP measurement (notebook 05, ``make bench``).

- :mod:`.timing`: ``profile_model``, the ceiling, FLOPs.
- :mod:`.variants`: inference variants against eager fp32.
- :mod:`.stages`: a cProfile breakdown into named stages.
- :mod:`.plots`: the figures of notebook 05.
- :mod:`.bench`: ``make bench`` rows of reference nets.
"""

from perceptlab.profiling.timing import *  # noqa: F401,F403
