"""The supervisor's settings (docs/design.md, "Supervisor")."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class SupervisorConfig:
    command_boost: float = 100.0  # priority added to a controller the user asked for
    command_timeout: float = 3.0  # s a request waits for its controller's pre-conditions
    guard_seconds: float = 0.05  # failing this soon after winning trips the loop guard
    guard_cooldown: float = 0.5  # s the guarded controller sits out
    domain_limit: float = 6.0  # learned margins count within this many std of the data
    # Outside that region a learned pre-condition's controller is judged by its manual
    # pre-condition ("manual") or is not eligible at all ("no": learned-only bidding).
    outside_data: str = "manual"

    def __post_init__(self):
        if self.outside_data not in OUTSIDE_DATA:
            raise ValueError(f"outside_data must be one of {OUTSIDE_DATA}, "
                             f"got {self.outside_data!r}")


OUTSIDE_DATA = ("manual", "no")


def default_config() -> SupervisorConfig:
    return SupervisorConfig()
