"""Admin pieces for tool configurations and experiments: the experiment of a project (an inline on the
project's page) and the assignment form, whose tool configuration comes from the experiment unless
staff pick one. The logic lives in ``tasks.actions.experiments``; these forms only call it.
"""

from __future__ import annotations

from django import forms
from django.contrib import admin

from sane.errors import InputError
from tasks.actions.experiments import configuration_for
from tasks.configurations import CONFIGURATIONS, clean_configuration_list, configuration_name
from tasks.models import Assignment, Experiment

FROM_EXPERIMENT = ""


class ConfigurationListField(forms.CharField):
    """The experiment's configurations as text: names in order, separated by commas."""

    def prepare_value(self, value):
        return ", ".join(value) if isinstance(value, (list, tuple)) else value

    def to_python(self, value):
        value = super().to_python(value)
        try:
            return clean_configuration_list(value)
        except InputError as exc:
            raise forms.ValidationError(exc.reason) from None


class ExperimentForm(forms.ModelForm):
    """Tasks created while the experiment is active want configurations x assignments per configuration
    assignments; saving the project updates its draft tasks to that number."""

    configurations = ConfigurationListField(
        initial=", ".join(CONFIGURATIONS),
        help_text=f"The tool configurations to compare, in order, separated by commas: any of "
                  f"{', '.join(CONFIGURATIONS)}. Every task is annotated under each of them by different workers; "
                  f"each worker meets them in turn, the order rotating from worker to worker and task to task "
                  f"(a Latin square), so learning effects and scene difficulty fall on all of them alike.")

    class Meta:
        model = Experiment
        fields = ("configurations", "assignments_per_configuration", "active", "description")


class ExperimentInline(admin.StackedInline):
    model = Experiment
    form = ExperimentForm
    extra = 0
    max_num = 1
    can_delete = True
    verbose_name = "experiment"
    verbose_name_plural = "experiment (a balanced comparison of tool configurations)"


class AssignmentForm(forms.ModelForm):
    """``tool_config`` offers the configurations; a new assignment left on "from the experiment" gets
    ``configuration_for`` (the Latin square's pick, or full without an active experiment). A value
    written before configurations had names stays selectable on its assignment."""

    tool_config = forms.ChoiceField(required=False, help_text="what the annotation tool enables for this assignment")

    class Meta:
        model = Assignment
        fields = "__all__"

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        choices = [(n, n) for n in CONFIGURATIONS]
        current = self.instance.tool_config if self.instance.pk else None
        if current is None:
            choices.insert(0, (FROM_EXPERIMENT, "from the project's experiment (else full)"))
            self.initial.setdefault("tool_config", FROM_EXPERIMENT)
        elif current not in CONFIGURATIONS:
            choices.append((current, f"{current} (older value, read as {configuration_name(current)})"))
        self.fields["tool_config"].choices = choices

    def clean(self):
        data = super().clean()
        if data.get("tool_config") == FROM_EXPERIMENT or not data.get("tool_config"):
            task = data.get("task") or (self.instance.task if self.instance.task_id else None)
            if self.instance.pk:
                data["tool_config"] = self.instance.tool_config
            elif task is not None:
                data["tool_config"] = configuration_for(task, annotator=data.get("annotator"), user=data.get("user"))
        return data
