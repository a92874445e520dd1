"""The annotation tool's REST API (DRF + drf-spectacular): assignments, frames, boxes, engine calls."""
