import django.db.models.deletion
from django.db import migrations, models


class Migration(migrations.Migration):

    dependencies = [
        ("workers", "0003_worker_annotator"),
        ("tasks", "0004_annotator_from_worker"),
    ]

    operations = [
        migrations.AlterField(
            model_name="worker",
            name="annotator",
            field=models.OneToOneField(on_delete=django.db.models.deletion.PROTECT, related_name="worker",
                                       to="tasks.annotator",
                                       help_text="the work's identity of this worker (trust, blocked, assignments)"),
        ),
        migrations.RemoveField(model_name="worker", name="trust_score"),
        migrations.RemoveField(model_name="worker", name="blocked"),
        migrations.RemoveField(model_name="worker", name="blocked_reason"),
        migrations.CreateModel(
            name="TrustChange",
            fields=[
                ("id", models.BigAutoField(auto_created=True, primary_key=True, serialize=False, verbose_name="ID")),
                ("before", models.FloatField()),
                ("after", models.FloatField()),
                ("at", models.DateTimeField(auto_now_add=True)),
                ("assignment", models.OneToOneField(on_delete=django.db.models.deletion.CASCADE,
                                                    related_name="trust_change", to="tasks.assignment")),
                ("report", models.ForeignKey(null=True, on_delete=django.db.models.deletion.SET_NULL,
                                             related_name="trust_changes", to="tasks.qareport")),
            ],
            options={"ordering": ["at", "pk"]},
        ),
    ]
