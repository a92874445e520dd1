"""URLs of the tasks app: the annotation pages and the annotation API (``api/``)."""

from django.urls import include, path

from tasks import views
from tasks.api import urls as api_urls

app_name = "tasks"
urlpatterns = [
    path("annotate/assignment/<int:pk>/", views.annotate_staff, name="annotate-staff"),
    path("annotate/<str:signed>/", views.annotate, name="annotate"),
    path("api/", include(api_urls)),
]
