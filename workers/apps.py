from django.apps import AppConfig


class WorkersConfig(AppConfig):
    """The crowd: workers, crowd backends (built-in links, MTurk), payments."""

    name = "workers"
    verbose_name = "Crowd"

    def ready(self):
        from workers import receivers  # imports the crowd's models: only once the app registry is ready

        receivers.connect()
