"""Scenario files: loading, the schema, errors, overrides, the model-dependent checks, and
what a scenario builds."""
