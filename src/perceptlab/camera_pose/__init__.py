"""Paper 004 (Wattanacheep and Chitsobhuk): camera pose from VGG19 fc7 features with LSA.

- :mod:`.formats`   Cambridge Landmarks ``dataset_*.txt`` and CMU Panoptic calibration I/O
- :mod:`.twins`     the indoor "Dome" and outdoor "Map" synthetic twins (perceptlab.sim)
- :mod:`.features`  VGG19 fc7 features (section 2.1) with an on-disk cache
- :mod:`.lsa`       Latent Semantic Analysis by truncated SVD (section 2.1)
- :mod:`.models`    combined-domain CNN pair (2.1.1), domain-specific and relationship
                    agents (2.1.2)
- :mod:`.experiment` training sets 1-3, training, the Eq. 1 metric and median errors (section 3)
- :mod:`.pipeline`  one training set end to end (LSA, combined model, agents, Methods A and B)
- :mod:`.data`      the two domains as Cambridge splits, locations, pooled arrays
- :mod:`.report`    Tables 1 and 2, the claims of section 3.3, metrics.json blocks
- :mod:`.plots`     the notebook's figures
- :mod:`.stubs`, :mod:`.bench`  ``make stubs`` and ``make bench`` (VGG19 fc7 images/s)
"""
