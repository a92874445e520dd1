"""Write logic of the crowd: publishing, enrolment, submission, sync, decisions and payments, policy.

The annotation side calls ``workers.actions.submission.on_assignment_submitted(assignment)``.
"""
