"""The local Prefect server twinframe starts: `prefect server start`, with SQLite write transactions begun IMMEDIATE.

    python -m twinframe.flows.engine.prefect_server server start --host 127.0.0.1 --port 4200

Prefect's SQLite transactions begin DEFERRED unless a call asks for a write lock: one that reads first
and then writes (creating a task run reads the flow run's labels first, for one) fails at once with
"database is locked" whenever another connection committed in between, since SQLite cannot wait for
the lock there. The client is answered 503 and retries 2 s later, then 4 s: a batch of 16 runs on two
workers lost 6-12 s of its 28 s that way. Taking the write lock at BEGIN (what Prefect does itself for
the transactions it knows read before writing) makes a transaction that meets another writer wait its
turn in SQLite's busy timeout (60 s) instead. Only SQLite, and only the server twinframe starts: a
user's own server keeps its own settings. Should a later Prefect move what is changed here, the server
starts as Prefect ships it and says so in its log.
"""
from __future__ import annotations

import sys
from contextlib import asynccontextmanager


def immediate_sqlite_transactions() -> bool:
    """Make every transaction Prefect's SQLite configuration begins take the write lock at once; True if done."""
    try:
        from prefect.server.database.configurations import AioSqliteConfiguration
        deferred_or_not = AioSqliteConfiguration.begin_transaction
    except (ImportError, AttributeError):
        return False
    if getattr(deferred_or_not, "twinframe_immediate", False):
        return True

    @asynccontextmanager
    async def begin_transaction(self, session, with_for_update: bool = False):
        async with deferred_or_not(self, session, with_for_update=True) as transaction:
            yield transaction

    begin_transaction.twinframe_immediate = True
    AioSqliteConfiguration.begin_transaction = begin_transaction
    return True


def main(argv: list[str]) -> None:
    if not immediate_sqlite_transactions():
        print("twinframe: Prefect's SQLite configuration has no begin_transaction here; its transactions "
              "stay as Prefect begins them (a busy moment may answer 503 and the client retries)", file=sys.stderr)
    from prefect.cli import app
    sys.argv = ["prefect", *argv]
    app()


if __name__ == "__main__":
    main(sys.argv[1:])
