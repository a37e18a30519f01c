"""User commands: `TIME:CONTROLLER` strings that ask for a voluntary controller, and
`TIME:stop`, which asks the active controller to come to a stop (walk does)."""

from __future__ import annotations

import re
from typing import NamedTuple

from mjx_compose.errors import UserError

STOP = "stop"


class UserCommand(NamedTuple):
    time: float
    controller: str


def parse_command(text: str) -> UserCommand:
    """'1.5:walk' -> UserCommand(1.5, 'walk'); '8:stop' -> UserCommand(8.0, 'stop')."""
    match = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*:\s*([A-Za-z_][\w-]*)\s*", text)
    if not match:
        raise UserError(f"malformed command {text!r}; expected TIME:CONTROLLER or TIME:stop, e.g. 1.5:walk")
    return UserCommand(float(match.group(1)), match.group(2))
