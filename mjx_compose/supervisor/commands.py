"""User commands: `TIME:CONTROLLER` strings that ask for a voluntary controller."""

from __future__ import annotations

import re
from typing import NamedTuple

from mjx_compose.errors import UserError

class UserCommand(NamedTuple):
    time: float
    controller: str


def parse_command(text: str) -> UserCommand:
    """'1.5:protective-step' -> UserCommand(1.5, 'protective-step')."""
    match = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*:\s*([A-Za-z_][\w-]*)\s*", text)
    if not match:
        raise UserError(f"malformed command {text!r}; expected TIME:CONTROLLER, e.g. 1.5:protective-step")
    return UserCommand(float(match.group(1)), match.group(2))
