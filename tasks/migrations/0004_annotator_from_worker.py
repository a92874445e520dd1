"""Assignments and tool settings name the annotator instead of the crowd's worker row.

Reads the crowd's historical Worker rows once (data only); after this the work's models no longer
refer to the crowd.
"""

from django.db import migrations


def forwards(apps, schema_editor):
    Assignment = apps.get_model("tasks", "Assignment")
    ToolSettings = apps.get_model("tasks", "ToolSettings")
    Worker = apps.get_model("workers", "Worker")
    annotator_of = dict(Worker.objects.values_list("pk", "annotator_id"))
    for pk, worker_id in Assignment.objects.exclude(worker=None).values_list("pk", "worker_id"):
        Assignment.objects.filter(pk=pk).update(annotator_id=annotator_of[worker_id])
    for pk, worker_id in ToolSettings.objects.exclude(worker=None).values_list("pk", "worker_id"):
        ToolSettings.objects.filter(pk=pk).update(annotator_id=annotator_of[worker_id])


def backwards(apps, schema_editor):
    Assignment = apps.get_model("tasks", "Assignment")
    ToolSettings = apps.get_model("tasks", "ToolSettings")
    Worker = apps.get_model("workers", "Worker")
    worker_of = {a: w for w, a in Worker.objects.values_list("pk", "annotator_id")}
    for pk, annotator_id in Assignment.objects.exclude(annotator=None).values_list("pk", "annotator_id"):
        Assignment.objects.filter(pk=pk).update(worker_id=worker_of.get(annotator_id))
    for pk, annotator_id in ToolSettings.objects.exclude(annotator=None).values_list("pk", "annotator_id"):
        ToolSettings.objects.filter(pk=pk).update(worker_id=worker_of.get(annotator_id))


class Migration(migrations.Migration):

    dependencies = [
        ("tasks", "0003_annotator"),
        ("workers", "0003_worker_annotator"),
    ]

    operations = [migrations.RunPython(forwards, backwards)]
