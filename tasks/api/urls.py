"""Routes of the annotation API, included under ``api/`` by ``tasks.urls`` (names ``tasks:api-*``)."""

from django.urls import path

from tasks.api import image_views, views

A = "assignments/<int:pk>/"
F = A + "frames/<int:index>/"

urlpatterns = [
    path(A, views.AssignmentDetail.as_view(), name="api-assignment"),
    path(F + "points", views.FramePoints.as_view(), name="api-frame-points"),
    path(F + "proposals/", views.FrameProposals.as_view(), name="api-frame-proposals"),
    path(F + "images/<str:camera>/", image_views.FrameImage.as_view(), name="api-frame-image"),
    path(F + "oneclick/", views.OneClick.as_view(), name="api-oneclick"),
    path(F + "image-click/", image_views.ImageClick.as_view(), name="api-image-click"),
    path(F + "refit/", views.Refit.as_view(), name="api-refit"),
    path(F + "estimate-height/", views.EstimateHeight.as_view(), name="api-estimate-height"),
    path(F + "track/", views.Track.as_view(), name="api-track"),
    path(F + "carry/", views.Carry.as_view(), name="api-carry"),
    path(F + "interpolate/", views.Interpolate.as_view(), name="api-interpolate"),
    path(A + "track-proposals/", views.TrackProposals.as_view(), name="api-track-proposals"),
    path(A + "track-size/", views.TrackSize.as_view(), name="api-track-size"),
    path(A + "boxes/", views.BoxList.as_view(), name="api-boxes"),
    path(A + "boxes/<uuid:uid>/", views.BoxDetail.as_view(), name="api-box"),
    path(A + "sync/", views.Sync.as_view(), name="api-sync"),
    path(A + "events/", views.Events.as_view(), name="api-events"),
    path(A + "settings/", views.Settings.as_view(), name="api-settings"),
    path(A + "submit/", views.Submit.as_view(), name="api-submit"),
    path(A + "timing/", views.Timing.as_view(), name="api-timing"),
]
