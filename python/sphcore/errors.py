"""The errors of sphcore's API."""


class SceneError(ValueError):
    """A scene (file, name or field) is invalid. The message names the field, the value and what is allowed."""


class SimulationError(RuntimeError):
    """A run went non-finite. The message names the step, the particle and the quantity."""


class BackendError(RuntimeError):
    """A backend was asked for that is not built or cannot run here; the message says why."""
