from django.apps import AppConfig


class WorkersConfig(AppConfig):
    """The crowd: workers, crowd backends (built-in links, MTurk), payments."""

    name = "workers"
    verbose_name = "Crowd"
