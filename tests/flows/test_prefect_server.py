"""The local Prefect server's SQLite transactions: a read-then-write transaction that meets another writer waits."""
from __future__ import annotations

import subprocess
import sys
import time

from twinframe.flows.engine import prefect_env

# Two transactions on Prefect's own SQLite configuration: the first reads, the second then writes and tries to
# commit, the first writes. Begun DEFERRED (Prefect's default) the first fails at once with "database is
# locked", which the server answers 503 (the client retries 2 s later); begun IMMEDIATE the second waits.
_COLLIDE = """
import asyncio, sys
import sqlalchemy as sa

async def main(path, immediate):
    if immediate:
        from twinframe.flows.engine.prefect_server import immediate_sqlite_transactions
        assert immediate_sqlite_transactions() and immediate_sqlite_transactions()    # twice is once
    from prefect.server.database.configurations import AioSqliteConfiguration
    cfg = AioSqliteConfiguration(connection_url=f"sqlite+aiosqlite:///{path}")
    engine = await cfg.engine()
    async with engine.begin() as conn:
        await conn.execute(sa.text("CREATE TABLE t (x INTEGER)"))
    read, written = asyncio.Event(), asyncio.Event()

    async def read_then_write():
        async with await cfg.session(engine) as session, cfg.begin_transaction(session):
            await session.execute(sa.text("SELECT count(*) FROM t"))
            read.set()
            await asyncio.wait([asyncio.ensure_future(written.wait())], timeout=0.5)
            await session.execute(sa.text("INSERT INTO t VALUES (1)"))

    async def write():
        await read.wait()
        async with await cfg.session(engine) as session, cfg.begin_transaction(session):
            await session.execute(sa.text("INSERT INTO t VALUES (2)"))
        written.set()

    try:
        await asyncio.gather(read_then_write(), write())
        async with engine.connect() as conn:
            return f"ok {(await conn.execute(sa.text('SELECT count(*) FROM t'))).scalar()}"
    except sa.exc.OperationalError as e:
        return f"error: {e.orig}"
    finally:
        await engine.dispose()

print(asyncio.run(main(sys.argv[1], sys.argv[2] == "immediate")))
"""


def _collide(tmp_path, mode: str) -> str:
    out = subprocess.run([sys.executable, "-c", _COLLIDE, str(tmp_path / f"{mode}.db"), mode], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout.strip()


def test_prefects_deferred_transactions_collide_as_the_server_meets_them(tmp_path):
    # If this starts passing, Prefect has fixed it upstream and prefect_server's change can go.
    assert _collide(tmp_path, "deferred") == "error: database is locked"


def test_the_local_servers_transactions_wait_for_each_other_instead(tmp_path):
    assert _collide(tmp_path, "immediate") == "ok 2"


def test_the_local_server_is_started_through_the_module_and_recognised_by_it(tmp_path, monkeypatch):
    monkeypatch.setenv("TWINFRAME_PREFECT_HOME", str(tmp_path))
    look_alike = _sleeper(prefect_env.SERVER_MODULE, "server", "start")
    try:
        (tmp_path / "server.pid").write_text(str(look_alike.pid))
        assert prefect_env.stop_server() is True
        assert look_alike.wait(timeout=10) == -15
    finally:
        if look_alike.poll() is None:
            look_alike.kill()


def test_the_module_runs_prefects_own_command_line():
    out = subprocess.run([sys.executable, "-m", prefect_env.SERVER_MODULE, "server", "start", "--help"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and "--port" in out.stdout, out.stderr[-2000:]


def test_only_the_local_server_started_through_the_module_counts_as_ours(tmp_path, monkeypatch):
    monkeypatch.setenv("TWINFRAME_PREFECT_HOME", str(tmp_path))
    assert not prefect_env.runs_our_server("http://127.0.0.1:4999/api")              # no pid file
    ours = _sleeper(prefect_env.SERVER_MODULE, "server", "start", "--host", "127.0.0.1", "--port", "4999")
    plain = _sleeper("prefect", "server", "start", "--port", "4999")
    try:
        (tmp_path / "server.pid").write_text(str(ours.pid))
        assert prefect_env.runs_our_server("http://127.0.0.1:4999/api")
        assert prefect_env.runs_our_server("http://localhost:4999/api/")
        assert not prefect_env.runs_our_server("http://127.0.0.1:4998/api")          # another port
        assert not prefect_env.runs_our_server("http://10.0.0.5:4999/api")           # another machine
        assert not prefect_env.runs_our_server("https://api.prefect.cloud/api/accounts/a/workspaces/w")
        (tmp_path / "server.pid").write_text(str(plain.pid))                          # Prefect's own command
        assert not prefect_env.runs_our_server("http://127.0.0.1:4999/api")
    finally:
        for proc in (ours, plain):
            proc.kill()
            proc.wait()


def _sleeper(*words: str) -> subprocess.Popen:
    """A process that only sleeps, with `words` on its command line, once they show there."""
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)", *words], start_new_session=True)
    deadline = time.monotonic() + 10
    while words[0] not in prefect_env._command_line(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.01)
    return proc
