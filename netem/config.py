"""Link-emulator configuration (scenario section ``[network]``)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class NetworkConfig(BaseModel):
    """Radio links between vessels. ``ideal`` delivers every message at the next step."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    profile: str = "ideal"
