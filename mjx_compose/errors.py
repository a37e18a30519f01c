"""Errors a user can fix by changing their input; the CLI prints them on one line and exits 2."""


class UserError(ValueError):
    """Bad input: an unknown name, a malformed file, a mismatched dimension."""


def unknown_name(kind: str, name: str, known) -> UserError:
    return UserError(f"unknown {kind} {name!r}; known: {', '.join(sorted(known))}")
