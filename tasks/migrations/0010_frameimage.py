# Camera images of a frame (issue 18): one stored PNG/JPEG per camera with its camera model.

import django.db.models.deletion
from django.db import migrations, models


class Migration(migrations.Migration):

    dependencies = [
        ('tasks', '0009_annotator_skilled'),
    ]

    operations = [
        migrations.CreateModel(
            name='FrameImage',
            fields=[
                ('id', models.BigAutoField(auto_created=True, primary_key=True, serialize=False, verbose_name='ID')),
                ('camera', models.CharField(help_text="the camera's name (image_2, CAM_FRONT, ...)", max_length=64)),
                ('file', models.FileField(max_length=500, upload_to='images/')),
                ('width', models.PositiveIntegerField()),
                ('height', models.PositiveIntegerField()),
                ('projection', models.JSONField(help_text='3x4 camera -> pixel projection, row-major (12 numbers)')),
                ('cam_from_lidar', models.JSONField(help_text='4x4 LiDAR -> camera transform, row-major (16 numbers)')),
                ('content_type', models.CharField(choices=[('image/png', 'PNG'), ('image/jpeg', 'JPEG')], max_length=20)),
                ('byte_size', models.PositiveIntegerField()),
                ('frame', models.ForeignKey(on_delete=django.db.models.deletion.CASCADE, related_name='images', to='tasks.frame')),
            ],
            options={
                'verbose_name': 'frame image',
                'verbose_name_plural': 'frame images',
                'ordering': ['frame', 'camera'],
                'constraints': [models.UniqueConstraint(fields=('frame', 'camera'), name='frame_image_camera_unique')],
            },
        ),
    ]
