from django.apps import AppConfig


class TasksConfig(AppConfig):
    """The annotation work: projects, scenes, frames, proposals, HITs, boxes, QA, jobs."""

    name = "tasks"
    verbose_name = "Annotation"

    def ready(self):
        from tasks import qa_jobs, signals  # models are loaded only now

        signals.assignment_submitted.connect(qa_jobs.on_assignment_submitted,
                                             dispatch_uid="tasks.queue_qa_on_submit")
