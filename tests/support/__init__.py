"""Helpers shared by the test suites (temporary servers, free ports)."""
