"""Session recording to MCAP: write, read back, and salvage files cut short by a crash."""

from studies.recording.channels import RECORDING_FORMAT_VERSION
from studies.recording.errors import RecordingError
from studies.recording.reader import RecordedMessage, SessionReader
from studies.recording.salvage import SalvageReport, salvage
from studies.recording.writer import SessionRecorder

__all__ = [
    "RECORDING_FORMAT_VERSION",
    "RecordedMessage",
    "RecordingError",
    "SalvageReport",
    "SessionReader",
    "SessionRecorder",
    "salvage",
]
