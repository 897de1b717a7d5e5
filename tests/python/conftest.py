"""Shared pytest configuration: hypothesis profiles (CI runs the same number of examples)."""

from hypothesis import HealthCheck, settings

settings.register_profile(
    "tvset",
    max_examples=80,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("tvset")
