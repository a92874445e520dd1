from django.contrib import admin
from django.urls import include, path
from drf_spectacular.views import SpectacularAPIView, SpectacularSwaggerView

from sane_platform import views

# Stored files (MEDIA_ROOT: raw points, payloads, segmentations, exports) are never served as
# public URLs, in any profile: the tool reads a frame's points through the API
# (/api/assignments/<id>/frames/<i>/points, its link or login checked) and the review page through
# its staff-only view (/review/frame/<id>/points).
urlpatterns = [
    path("", views.home, name="home"),
    path("healthz", views.healthz, name="healthz"),
    path("favicon.ico", views.favicon, name="favicon"),
    path("admin/", admin.site.urls),
    path("api/schema/", SpectacularAPIView.as_view(), name="api-schema"),
    path("api/docs/", SpectacularSwaggerView.as_view(url_name="api-schema"), name="api-docs"),
    path("review/", include("tasks.review_urls")),
    path("", include("tasks.urls")),
    path("", include("workers.urls")),
]
