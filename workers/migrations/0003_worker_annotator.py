"""Each worker gets its identity in the work (``tasks.Annotator``); trust and blocking move there."""

import django.db.models.deletion
from django.db import migrations, models


def forwards(apps, schema_editor):
    Worker = apps.get_model("workers", "Worker")
    Annotator = apps.get_model("tasks", "Annotator")
    for w in Worker.objects.all():
        label = w.display_name or f"{w.backend}:{w.external_id}"
        a = Annotator.objects.create(label=label[:200], trust=w.trust_score, blocked=w.blocked,
                                     blocked_reason=w.blocked_reason)
        Worker.objects.filter(pk=w.pk).update(annotator_id=a.pk)


def backwards(apps, schema_editor):
    Worker = apps.get_model("workers", "Worker")
    Annotator = apps.get_model("tasks", "Annotator")
    for w in Worker.objects.exclude(annotator=None):
        a = Annotator.objects.get(pk=w.annotator_id)
        Worker.objects.filter(pk=w.pk).update(trust_score=a.trust, blocked=a.blocked, blocked_reason=a.blocked_reason)


class Migration(migrations.Migration):

    dependencies = [
        ("workers", "0002_crowd"),
        ("tasks", "0003_annotator"),
    ]

    operations = [
        migrations.AddField(
            model_name="worker",
            name="annotator",
            field=models.OneToOneField(null=True, on_delete=django.db.models.deletion.PROTECT,
                                       related_name="worker", to="tasks.annotator",
                                       help_text="the work's identity of this worker (trust, blocked, assignments)"),
        ),
        migrations.RunPython(forwards, backwards),
    ]
