"""Recorded pilot inputs (RC sticks) and telemetry: import to mcap, load as numpy arrays.

Headings are compass radians (0 = north, clockwise); times seconds from the first sample.
"""
from .trace import PilotTrace, default_trace_path, load_trace
from .trace_import import TraceError, import_trace

__all__ = ["TraceError", "import_trace", "PilotTrace", "default_trace_path", "load_trace"]
