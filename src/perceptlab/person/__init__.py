"""Paper 000: depth-based multi-task person perception (region proposals, patches,
backbones, heads, von Mises loss, task weighting). See notebooks/04_multitask_person_net."""

from perceptlab.person.models import (
    BACKBONES,
    INPUT_SIZES,
    TASKS,
    BackboneSpec,
    PersonNet,
    build_person_net,
)

__all__ = ["BACKBONES", "INPUT_SIZES", "TASKS", "BackboneSpec", "PersonNet", "build_person_net"]
