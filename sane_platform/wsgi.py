import os

from django.core.wsgi import get_wsgi_application

os.environ.setdefault("DJANGO_SETTINGS_MODULE", "sane_platform.settings")
application = get_wsgi_application()


def _import_views() -> None:
    """Load the URLconf (and so every view, DRF and the engine) now, when the process starts, so a
    web process's first request costs what any other does (Django imports the URLconf lazily)."""
    from django.urls import get_resolver  # after get_wsgi_application: the settings must be configured

    get_resolver().url_patterns  # noqa: B018 - the attribute access is the import


_import_views()
