"""Training a project's segmenter on its own accepted labels (issue 19).

``data``: the labelled frames, split into training and held-back frames. ``runs``: starting a run
and the job body (train per seed with checkpoints, resume, register, judge). ``judging``: the
held-back scores and the promotion decision. ``registry``: the active model, pin, unpin, roll back.
``files``: checkpoints and model files in storage. ``lock``: one job per project at a time.
"""
