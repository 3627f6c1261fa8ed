"""Shared settings model: recipes are validated with errors that name the field."""

from pydantic import BaseModel, ConfigDict


class Settings(BaseModel):
    """Base of every settings block: unknown fields are errors, values are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True)
