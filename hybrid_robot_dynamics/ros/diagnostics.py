"""The one ``/diagnostics`` message builder of the package's nodes."""

from __future__ import annotations

from typing import Iterable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue


def diagnostic_array(stamp, name: str, level: int, message: str, hardware_id: str,
                     values: Iterable[tuple[str, str]]) -> DiagnosticArray:
    """A ``DiagnosticArray`` stamped ``stamp`` holding one status: ``level``
    (``DiagnosticStatus.OK/WARN/ERROR``), ``message`` and the ``(key, value)`` pairs."""
    status = DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id,
                              values=[KeyValue(key=k, value=v) for k, v in values])
    arr = DiagnosticArray(status=[status])
    arr.header.stamp = stamp
    return arr
