"""Admin of the model servers a project manager registers (docs/model-server.md): the token is typed
in, never shown back; "Check" calls /health, /setup and one test frame and shows what it found."""

from __future__ import annotations

from django import forms
from django.contrib import admin, messages
from django.utils.html import format_html

from sane.modelserver.client import ModelServerError
from tasks.actions.model_servers import check_server, server_version
from tasks.models import ModelServer

KEEP = "(set: leave empty to keep it)"


class ModelServerForm(forms.ModelForm):
    url = forms.URLField(assume_scheme="https", max_length=500,
                         help_text="the server's base URL: GET /health, POST /setup, POST /predict")
    token = forms.CharField(required=False, strip=True, widget=forms.PasswordInput(render_value=False),
                            help_text="sent as 'Authorization: Token ...'; never shown or logged. Empty keeps the "
                                      "stored one; tick 'clear token' to remove it")
    clear_token = forms.BooleanField(required=False, help_text="remove the stored token")

    class Meta:
        model = ModelServer
        fields = ("project", "name", "url", "token", "clear_token", "classes", "score_threshold", "enabled",
                  "timeout_seconds", "retries", "max_concurrent")

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        if self.instance.pk and self.instance.token:
            self.fields["token"].widget.attrs["placeholder"] = KEEP

    def clean_token(self):
        given = self.cleaned_data.get("token", "")
        return given if given else (self.instance.token if self.instance.pk else "")

    def save(self, commit=True):
        server = super().save(commit=False)
        if self.cleaned_data.get("clear_token"):
            server.token = ""
        if commit:
            server.save()
        return server


@admin.register(ModelServer)
class ModelServerAdmin(admin.ModelAdmin):
    form = ModelServerForm
    list_display = ("name", "project", "url", "enabled", "state", "server_model_version", "checked_at")
    list_filter = ("project", "enabled", "status")
    readonly_fields = ("status", "status_message", "checked_at", "server_model_version", "precompute_version")
    actions = ["check_servers"]

    @admin.display(description="status", ordering="status")
    def state(self, obj):
        if obj.status_message:
            return format_html('{} <span title="{}">({})</span>', obj.get_status_display(), obj.status_message,
                               obj.status_message[:80])
        return obj.get_status_display()

    @admin.display(description="precompute version")
    def precompute_version(self, obj):
        return server_version(obj) if obj.pk else "-"

    @admin.action(description="Check: /health, /setup and one test frame")
    def check_servers(self, request, queryset):
        for server in queryset:
            before = server_version(server)
            try:
                found = check_server(server)
            except ModelServerError as exc:
                self.message_user(request, f"{server.name}: {server.get_status_display()}: {exc.reason}",
                                  messages.ERROR)
            else:
                self.message_user(request, f"{server.name}: {found}", messages.SUCCESS)
                if server_version(server) != before and server.enabled:
                    self.message_user(request, f"{server.name}: a new model version: precompute the project's "
                                               "scenes again to get its proposals", messages.WARNING)
