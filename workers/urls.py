"""Crowd pages: built-in start links, completion codes, MTurk's external question and submit pages."""

from django.urls import path

from workers import views

app_name = "workers"
urlpatterns = [
    path("crowd/start/<str:slug>/", views.start, name="start"),
    path("crowd/a/<str:signed>/", views.assignment_page, name="assignment"),
    path("crowd/done/<str:signed>/", views.done, name="done"),
    path("crowd/mturk/submit/<str:signed>/", views.mturk_submit, name="mturk_submit"),
    path("crowd/mturk/<str:slug>/", views.mturk, name="mturk"),
    path("crowd/prolific/hooks/", views.prolific_hook, name="prolific_hook"),
    path("crowd/prolific/<str:slug>/", views.prolific, name="prolific"),
]
