"""Write logic of the annotation app, in one place: views, commands, admin and jobs call these."""
