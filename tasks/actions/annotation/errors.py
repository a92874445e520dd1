"""The annotation tool's refusals; ``status`` is the HTTP status the API answers with."""


class AnnotationError(Exception):
    """A refused request; ``status`` is the HTTP status the API answers with."""

    status = 400

    def __init__(self, message: str, **extra):
        super().__init__(message)
        self.message = message
        self.extra = extra


class Conflict(AnnotationError):
    """A stale or clashing write; ``extra['current']`` is what the server holds."""

    status = 409


class Closed(AnnotationError):
    """The assignment no longer takes changes (submitted, approved, rejected, expired)."""

    status = 409


class FeatureDisabled(AnnotationError):
    status = 403


class NotFound(AnnotationError):
    status = 404
