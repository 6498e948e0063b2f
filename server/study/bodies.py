"""Request bodies of the study API (``server/study/api.py``): strict pydantic models (and
the 422 response body).

Every body forbids unknown fields and coercion; ``tlx_comparisons`` turns the pairwise
comparisons into ``tlx`` records once their time stamps are plausible.
"""

from __future__ import annotations

from typing import Any

from fastapi import HTTPException
from pydantic import BaseModel, ConfigDict, Field
from pydantic.config import JsonDict

from server.study import tlx
from server.study.design import Method, Variant, WeightsMode
from server.study.timestamps import ImplausibleTimestampError, check_form

BODY_CONFIG = ConfigDict(extra="forbid", strict=True)
"""Every request body: no unknown fields, no coercion ("50" is not 50, false is not 0)."""
_RATING_SCHEMA: JsonDict = {"minimum": 0, "maximum": 100, "multipleOf": 5}


class ConditionIn(BaseModel):
    model_config = BODY_CONFIG
    method: Method = Field(description="teaching method")
    variant: Variant = Field("standard", description="dataset variant")


class StudyIn(BaseModel):
    model_config = BODY_CONFIG
    name: str = Field(min_length=1, max_length=100, description="unique study name")
    description: str = Field("", max_length=500, description="free text, no e-mail addresses")
    conditions: list[ConditionIn] = Field(
        default_factory=lambda: [
            ConditionIn(method="space_mouse"),
            ConditionIn(method="kinesthetic"),
        ],
        min_length=1,
        max_length=8,
    )
    trials_per_condition: int = Field(3, ge=1, le=100, description="recorded demos per condition")
    practice_per_method: bool = Field(True, description="one unrecorded practice run per method")
    weights_mode: WeightsMode = Field(
        "once", description="pairwise comparisons once per participant, or with every condition"
    )
    performance_scale: tlx.PerformanceScale = Field(
        "good_to_poor", description="Performance endpoints: 0 = Good (standard) or 0 = Poor"
    )
    seed: int = Field(0, ge=0, le=2**31 - 1, description="seeds the comparison order")


class ParticipantIn(BaseModel):
    model_config = BODY_CONFIG
    # The pattern is documented, and enforced by ``check_code`` with a clearer message.
    code: str = Field(
        min_length=1,
        max_length=32,
        description="pseudonym such as P01 (letters, digits, '-', '_'; never an e-mail)",
        json_schema_extra={"pattern": "^[A-Za-z0-9][A-Za-z0-9_-]*$"},
    )


class BlockIn(BaseModel):
    model_config = BODY_CONFIG
    new_session: bool = Field(False, description="close the open session and start a new one")


class DemoLinkIn(BaseModel):
    model_config = BODY_CONFIG
    demo_id: int = Field(ge=0, le=2**63 - 1, description="demo id in the catalogue")


class ComparisonIn(BaseModel):
    model_config = BODY_CONFIG
    left: tlx.Subscale
    right: tlx.Subscale
    winner: tlx.Subscale
    answered_at: float | None = Field(None, description="client time [s since epoch], finite")


class RatingsIn(BaseModel):
    model_config = BODY_CONFIG
    mental: int | float | None = Field(None, json_schema_extra=_RATING_SCHEMA)
    physical: int | float | None = Field(None, json_schema_extra=_RATING_SCHEMA)
    temporal: int | float | None = Field(None, json_schema_extra=_RATING_SCHEMA)
    performance: int | float | None = Field(None, json_schema_extra=_RATING_SCHEMA)
    effort: int | float | None = Field(None, json_schema_extra=_RATING_SCHEMA)
    frustration: int | float | None = Field(None, json_schema_extra=_RATING_SCHEMA)


class WeightsIn(BaseModel):
    model_config = BODY_CONFIG
    comparisons: list[ComparisonIn] = Field(max_length=30)
    started_at: float | None = Field(
        None, description="when the form was shown [s since epoch], finite"
    )


class TlxIn(BaseModel):
    model_config = BODY_CONFIG
    ratings: RatingsIn
    comparisons: list[ComparisonIn] | None = Field(
        None, max_length=30, description="only in per_condition studies"
    )
    started_at: float | None = Field(
        None, description="when the form was shown [s since epoch], finite"
    )


def tlx_comparisons(
    items: list[ComparisonIn] | None, started_at: float | None
) -> list[tlx.Comparison] | None:
    """The comparisons as ``tlx`` records, once their and the form's time stamps are plausible
    (checked here: FastAPI cannot echo inf in a 422 body)."""
    try:
        check_form(started_at, [c.answered_at for c in items or ()])
    except ImplausibleTimestampError as exc:
        raise HTTPException(422, str(exc)) from None
    if items is None:
        return None
    return [
        tlx.Comparison(left=c.left, right=c.right, winner=c.winner, answered_at=c.answered_at)
        for c in items
    ]


class StudyInvalidBody(BaseModel):
    """422 body: a message from the study rules, or the request-validation error list."""

    detail: str | list[dict[str, Any]]
