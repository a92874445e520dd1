"""Strict input and one error shape for the annotation API.

Every error the API answers is JSON: ``{"detail": "<one sentence>", "errors": {<field>: [...]}}``
(``errors`` only when a serializer refused fields). Bodies are JSON only, at most
``DATA_UPLOAD_MAX_MEMORY_SIZE`` bytes (413 above), nested at most ``MAX_DEPTH`` deep, and hold no NUL
character or lone surrogate in any string (400).
"""

from __future__ import annotations

import json

from django.conf import settings
from django.http import JsonResponse
from rest_framework import exceptions, serializers, status
from rest_framework.parsers import JSONParser
from rest_framework.views import exception_handler as drf_exception_handler

MAX_DEPTH = 32


class PayloadTooLarge(exceptions.APIException):
    status_code = status.HTTP_413_REQUEST_ENTITY_TOO_LARGE
    default_detail = "the request body is too large"
    default_code = "too_large"


def bad_string(value: str) -> str | None:
    """Why a string cannot be stored (PostgreSQL text holds no NUL; UTF-8 holds no lone surrogate)."""
    if "\x00" in value:
        return "strings may not contain the NUL character"
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        return "strings may not contain lone surrogates"
    return None


def check_tree(data, max_depth: int = MAX_DEPTH) -> None:
    """ParseError when the parsed JSON nests deeper than ``max_depth`` or holds a bad string."""
    stack = [(data, 1)]
    while stack:
        value, depth = stack.pop()
        if isinstance(value, (dict, list)):
            if depth > max_depth:
                raise exceptions.ParseError(f"JSON nested deeper than {max_depth} levels")
            items = value.items() if isinstance(value, dict) else ((None, v) for v in value)
            for key, item in items:
                if key is not None:
                    reason = bad_string(key)
                    if reason:
                        raise exceptions.ParseError(reason)
                stack.append((item, depth + 1))
        elif isinstance(value, str):
            reason = bad_string(value)
            if reason:
                raise exceptions.ParseError(reason)


class StrictJSONParser(JSONParser):
    """JSON bodies with a size limit (413), a nesting limit and no NUL or lone surrogate (400)."""

    def parse(self, stream, media_type=None, parser_context=None):
        limit = settings.DATA_UPLOAD_MAX_MEMORY_SIZE
        request = (parser_context or {}).get("request")
        try:
            length = int(request.META.get("CONTENT_LENGTH") or 0) if request is not None else 0
        except ValueError:
            length = 0
        if limit is not None and length > limit:
            raise PayloadTooLarge(f"the request body is larger than {limit} bytes")
        raw = stream.read(limit + 1) if limit is not None else stream.read()
        if limit is not None and len(raw) > limit:
            raise PayloadTooLarge(f"the request body is larger than {limit} bytes")
        try:
            data = json.loads(raw.decode((parser_context or {}).get("encoding") or "utf-8"),
                              parse_constant=_no_constant)
        except RecursionError:
            raise exceptions.ParseError(f"JSON nested deeper than {MAX_DEPTH} levels") from None
        except (ValueError, UnicodeDecodeError) as exc:
            raise exceptions.ParseError(f"JSON parse error: {exc}") from None
        check_tree(data)
        return data


def _no_constant(name):
    raise ValueError(f"{name} is not a JSON number")


def flat_detail(detail):
    """The first message of a DRF error detail, as one string."""
    if isinstance(detail, dict):
        for key, value in detail.items():
            inner = flat_detail(value)
            return f"{key}: {inner}" if key != "non_field_errors" else inner
        return "invalid input"
    if isinstance(detail, list):
        return flat_detail(detail[0]) if detail else "invalid input"
    return str(detail)


def exception_handler(exc, context):
    """DRF's handler, every answer reshaped to ``{"detail": str, "errors"?: {...}}``."""
    response = drf_exception_handler(exc, context)
    if response is None:
        return None
    data = response.data
    if isinstance(exc, exceptions.ValidationError):
        errors = data if isinstance(data, dict) else {"non_field_errors": data}
        response.data = {"detail": flat_detail(errors), "errors": errors}
    elif isinstance(data, dict) and "detail" in data:
        response.data = {**data, "detail": str(data["detail"])}
    else:
        response.data = {"detail": flat_detail(data)}
    return response


class StrictFieldsMixin:
    """A serializer that refuses keys it does not know (a typo is not silently ignored)."""

    def to_internal_value(self, data):
        if isinstance(data, dict):
            unknown = sorted(str(k) for k in set(data) - set(self.fields))
            if unknown:
                raise serializers.ValidationError({k: ["unknown field"] for k in unknown})
        return super().to_internal_value(data)


class StrictBooleanField(serializers.BooleanField):
    """true or false only: no "no", "yes", 0 or 1."""

    def to_internal_value(self, data):
        if data is True or data is False:
            return data
        self.fail("invalid", input=data)


class StrictIntegerField(serializers.IntegerField):
    """A JSON integer only (no "3", no 3.5, no true)."""

    def to_internal_value(self, data):
        if isinstance(data, bool) or not isinstance(data, int):
            self.fail("invalid")
        return super().to_internal_value(data)


class StrictFloatField(serializers.FloatField):
    """A finite JSON number only (no strings, no booleans)."""

    def to_internal_value(self, data):
        if isinstance(data, bool) or not isinstance(data, (int, float)):
            self.fail("invalid")
        value = super().to_internal_value(data)
        if value != value or value in (float("inf"), float("-inf")):
            self.fail("invalid")
        return value


class StrictCharField(serializers.CharField):
    """A JSON string only (no numbers turned into strings)."""

    def to_internal_value(self, data):
        if not isinstance(data, str):
            self.fail("invalid")
        return super().to_internal_value(data)


class JSONErrorMiddleware:
    """API URLs answer 400/404/405/413 as JSON (``{"detail": ...}``), not Django's HTML pages."""

    def __init__(self, get_response):
        self.get_response = get_response

    def __call__(self, request):
        response = self.get_response(request)
        if (request.path.startswith("/api/") and response.status_code >= 400
                and not response.get("Content-Type", "").startswith("application/json")):
            reason = {404: "not found", 400: "bad request", 413: "the request body is too large"}.get(
                response.status_code, response.reason_phrase.lower())
            return JsonResponse({"detail": reason}, status=response.status_code)
        return response
