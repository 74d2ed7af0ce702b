"""The package's one exception base."""


class DualArmError(ValueError):
    """Bad input to dualarm_gym: the message names what was received and what is allowed."""


def choice_error(what: str, received: object, allowed) -> DualArmError:
    """An error for a value outside a fixed set of choices, listing the valid ones."""
    return DualArmError(f"unknown {what} {received!r}; valid choices: {sorted(allowed)}")
