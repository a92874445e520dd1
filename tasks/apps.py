from django.apps import AppConfig


class TasksConfig(AppConfig):
    """The annotation work: projects, scenes, frames, proposals, HITs, boxes, QA, jobs."""

    name = "tasks"
    verbose_name = "Annotation"
