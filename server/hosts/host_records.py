"""HostRecords: a host's own handle on the study database, which never runs crash recovery.

`StudyRecords.db` salvages every session left `running` when it opens the database: right for the app,
which opens it once at its start, before any host runs; wrong for a host, which would mark every other
host's running session `recovered`. The app recovers a dead host's one session itself
(`server.hosts.host_recovery`).
"""

from __future__ import annotations

from studies.run.study_records import StudyRecords
from studies.storage.private_files import private_dir


class HostRecords(StudyRecords):
    @property
    def db(self):
        with self._lock:
            if self._db is None:
                from studies.storage.database import open_database

                private_dir(self.data_dir)
                self._db = open_database(self.database_url)
            return self._db
