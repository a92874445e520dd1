"""URLs of the workers app (views come with later issues)."""

app_name = "workers"
urlpatterns: list = []
