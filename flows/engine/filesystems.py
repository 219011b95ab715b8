"""Which kind of filesystem a folder is on: a store on a network filesystem cannot use SQLite's WAL.

WAL keeps its index in memory shared by every process that opens the database; processes on
different machines of one network mount do not share memory, so there SQLite needs a rollback
journal (https://www.sqlite.org/wal.html, "WAL does not work over a network filesystem"). On a local
disk WAL is much cheaper: opening the stage index writes its settings, which with a rollback journal
costs an fsync each (0.1 s an open here, against 0.02 s with WAL).
"""
from __future__ import annotations

import os
from pathlib import Path

# Filesystems that machines share, by the type name Linux gives them in /proc/self/mounts; every FUSE
# filesystem counts (sshfs, s3fs, gcsfuse, juicefs...), since a FUSE mount may be served from anywhere.
NETWORK_TYPES = frozenset({"nfs", "nfs4", "cifs", "smb3", "smbfs", "ceph", "glusterfs", "lustre", "gpfs",
                           "beegfs", "9p", "afs", "gfs2", "ocfs2", "fuse", "fuseblk", "virtiofs"})


def is_network_filesystem(path: Path, mounts_text: str | None = None) -> bool:
    """True when `path` lies on a filesystem other machines may share (False when it cannot be told)."""
    if mounts_text is None:
        try:
            mounts_text = Path("/proc/self/mounts").read_text()
        except OSError:                       # not Linux: no mount table to read; assume a local disk
            return False
    target = os.path.realpath(path)
    best, kind = "", ""
    for line in mounts_text.splitlines():
        fields = line.split()
        if len(fields) < 3:
            continue
        mount = fields[1].replace("\\040", " ")
        inside = target == mount or target.startswith(mount.rstrip("/") + "/")
        if inside and len(mount) >= len(best):
            best, kind = mount, fields[2]
    return kind in NETWORK_TYPES or kind.startswith("fuse.")
