"""The work's own annotator identity (the crowd's Worker will point at it)."""

import django.db.models.deletion
from django.db import migrations, models


class Migration(migrations.Migration):

    dependencies = [
        ("tasks", "0002_annotation_tool"),
    ]

    operations = [
        migrations.CreateModel(
            name="Annotator",
            fields=[
                ("id", models.BigAutoField(auto_created=True, primary_key=True, serialize=False, verbose_name="ID")),
                ("label", models.CharField(help_text="name shown in QA reports and on the review page",
                                           max_length=200)),
                ("trust", models.FloatField(default=0.5,
                                            help_text="0..1: weight of this annotator's boxes in the consensus")),
                ("blocked", models.BooleanField(default=False, help_text="may not open or change any assignment")),
                ("blocked_reason", models.CharField(blank=True, max_length=500)),
                ("created_at", models.DateTimeField(auto_now_add=True)),
            ],
            options={"ordering": ["label", "pk"]},
        ),
        migrations.AddField(
            model_name="assignment",
            name="annotator",
            field=models.ForeignKey(blank=True, help_text="outside (crowd) annotator", null=True,
                                    on_delete=django.db.models.deletion.PROTECT, related_name="assignments",
                                    to="tasks.annotator"),
        ),
        migrations.AddField(
            model_name="toolsettings",
            name="annotator",
            field=models.OneToOneField(blank=True, null=True, on_delete=django.db.models.deletion.CASCADE,
                                       related_name="tool_settings", to="tasks.annotator"),
        ),
    ]
