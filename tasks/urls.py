"""URLs of the tasks app (views come with later issues)."""

app_name = "tasks"
urlpatterns: list = []
