"""The project's one exception hierarchy.

Every error a user can cause derives from :class:`FreefloatError`; the CLI maps it to exit code 2.
Messages say what was wrong, where (file, element, key, line), what is allowed and how to fix it.
"""

from __future__ import annotations


class FreefloatError(Exception):
    """Base class of every error freefloat raises on bad input or usage."""

    def __reduce__(self):
        # picklable whatever a subclass's __init__ takes: a refusal raised in a worker process
        # (freefloat check, campaigns) reaches the parent as itself, message and attributes
        return _rebuild, (type(self), str(self), dict(self.__dict__))


def _rebuild(cls: type, message: str, attrs: dict) -> FreefloatError:
    exc = cls.__new__(cls)
    Exception.__init__(exc, message)
    exc.__dict__.update(attrs)
    return exc


class ModelError(FreefloatError):
    """An MJCF model that the harness cannot use, with the file and offending element.

    Attributes:
        path: the model file (or ``"<string>"`` for inline XML).
        element: the offending element, e.g. ``joint 'j2'`` or ``option/gravity``; may be empty.
    """

    def __init__(self, path: str, element: str, problem: str, fix: str = "") -> None:
        self.path = str(path)
        self.element = element
        self.problem = problem
        self.fix = fix
        where = f"{self.path}: {element}: " if element else f"{self.path}: "
        super().__init__(where + problem + (f" Fix: {fix}" if fix else ""))


class MissingSiteError(ModelError):
    """The model has no site of the requested name (``site`` holds it): a scenario's
    ``ee_site`` can then be named as the cause instead of the model."""

    def __init__(self, path: str, site: str, problem: str, fix: str = "") -> None:
        self.site = site
        super().__init__(path, f"site '{site}'", problem, fix)


class FrameError(FreefloatError):
    """A frame (site/body) name that the model does not have."""


class ControllerError(FreefloatError):
    """Invalid controller configuration (gains, limits, task size)."""
