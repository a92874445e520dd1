import django.db.models.deletion
from django.conf import settings
from django.db import migrations, models


class Migration(migrations.Migration):

    dependencies = [
        ("tasks", "0004_annotator_from_worker"),
        migrations.swappable_dependency(settings.AUTH_USER_MODEL),
    ]

    operations = [
        migrations.RemoveField(model_name="assignment", name="worker"),
        migrations.RemoveField(model_name="toolsettings", name="worker"),
        migrations.AlterField(
            model_name="assignment",
            name="user",
            field=models.ForeignKey(blank=True, help_text="staff annotator (instead of a crowd annotator)", null=True,
                                    on_delete=django.db.models.deletion.PROTECT, related_name="assignments",
                                    to=settings.AUTH_USER_MODEL),
        ),
    ]
