"""Names shared by ``bimanual eval``/``model train``, the REST schemas and the registry: model
kinds and observation groups, each spelled once. Imports nothing heavy, so CLIs and schemas may
import it freely.
"""

from __future__ import annotations

from typing import Literal, get_args

__all__ = ["MODEL_KINDS", "OBSERVE_GROUP_NAMES", "ModelKind", "ObserveGroup"]

ModelKind = Literal["enbip", "promp", "promp_dtw", "bc"]
"""EnBIP (the paper's model), ProMP, ProMP with a DTW clock, behaviour cloning."""
MODEL_KINDS: tuple[ModelKind, ...] = get_args(ModelKind)

ObserveGroup = Literal["joints", "ft", "bracket"]
"""Observed modalities: joint positions, wrist force/torque, bracket pose
(``learning.features.OBSERVE_GROUPS`` names each group's demo key)."""
OBSERVE_GROUP_NAMES: tuple[ObserveGroup, ...] = get_args(ObserveGroup)
