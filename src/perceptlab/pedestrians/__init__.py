"""Paper 002: pedestrians seen as skeletons (thesis, sections 3.4-3.5, 4.1-4.5, 5.2-5.5).

The skeleton twin (:mod:`.motion`, :mod:`.twin`), OpenPose JSON in and out
(:mod:`.openpose_io`, :mod:`.data`), the OpenPose-18 graph and ST-GCN (:mod:`.graph`,
:mod:`.stgcn`, :mod:`.actions`), head pose by PnP (:mod:`.headpose`), distances between
people (:mod:`.proximity`) and the end-to-end output (:mod:`.pipeline`).
"""

from perceptlab.pedestrians.motion import ACTIONS
from perceptlab.pedestrians.pipeline import PipelineModels, build_frame, build_models, run_pipeline

__all__ = ["ACTIONS", "PipelineModels", "build_frame", "build_models", "run_pipeline"]
