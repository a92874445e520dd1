"""URLs of the reviewer pages; the project includes them under ``review/`` (namespace ``review``)."""

from django.urls import path

from tasks import review_media as media
from tasks import review_views as v

app_name = "review"
urlpatterns = [
    path("", v.index, name="index"),
    path("project/<int:pk>/report/", v.project_report, name="project_report"),
    path("task/<int:pk>/", v.task_review, name="task"),
    path("task/<int:pk>/frame/<int:index>.json", v.frame_data, name="frame_data"),
    path("task/<int:pk>/accept/", v.accept_all, name="accept_all"),
    path("task/<int:pk>/add/", v.add_box, name="add_box"),
    path("task/<int:pk>/finish/", v.finish, name="finish"),
    path("task/<int:pk>/run-qa/", v.run_qa, name="run_qa"),
    path("box/<int:pk>/accept/", v.accept_box, name="accept_box"),
    path("box/<int:pk>/reject/", v.reject_box, name="reject_box"),
    path("box/<int:pk>/fix/", v.fix_box, name="fix_box"),
    path("frame/<int:pk>/points", media.frame_points, name="frame_points"),
    path("frame/<int:pk>/images/<str:camera>/", media.frame_image, name="frame_image"),
]
