"""Batches in parallel: the plan, worker processes here, and a real Dask cluster on loopback with killed workers."""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.flows.toybatch import computations, register
from twinframe.core.errors import ConfigError
from twinframe.flows import batch
from twinframe.flows.engine import parallel

REPO = Path(__file__).resolve().parents[2]
HOOK = Path(__file__).resolve().parent / "workerhook"


# ---------------------------------------------------------------------- the plan (no processes)

def test_plan_defaults_to_the_cores_here_and_never_more_workers_than_items():
    assert parallel.plan(items=100).workers == parallel.cores()
    assert parallel.plan(items=3, workers=8) == parallel.Plan("processes", workers=3, retries=1)
    assert parallel.plan(items=5, workers=1).kind == "serial"
    assert parallel.plan(items=1, workers=4).kind == "serial"


def test_plan_reads_cluster_addresses_and_local_clusters():
    assert parallel.plan(items=4, cluster="tcp://10.0.0.5:8786") == parallel.Plan("dask", address="tcp://10.0.0.5:8786")
    assert parallel.plan(items=4, cluster="local:3", retries=2) == parallel.Plan("dask", workers=3, retries=2)


@pytest.mark.parametrize("cluster", ["10.0.0.5:8786", "tcp://host", "local:", "http://x:1 y"])
def test_a_bad_cluster_address_is_a_config_error_that_shows_the_expected_form(cluster):
    with pytest.raises(ConfigError, match="expected the address of a running Dask scheduler, tcp://HOST:PORT"):
        parallel.plan(items=2, cluster=cluster)


def test_zero_workers_is_a_config_error():
    with pytest.raises(ConfigError, match="--workers 0: must be at least 1"):
        parallel.plan(items=2, workers=0)


def test_batch_settings_come_from_the_batch_file(tmp_path):
    cfg = tmp_path / "toy.yaml"
    cfg.write_text("flow: toybatch\ntask: count\n")
    f = tmp_path / "b.yaml"
    f.write_text("runs: [toy.yaml]\nbatch: {workers: 3, retries: 2}\n")
    items, settings = batch.read_batch(f)
    assert (len(items), settings.workers, settings.retries, settings.cluster) == (1, 3, 2, None)
    f.write_text("runs: [toy.yaml]\nbatch: {retries: -1}\n")
    with pytest.raises(ConfigError, match="batch.retries: Input should be greater than or equal to 0"):
        batch.read_batch(f)


def test_the_command_line_wins_then_the_batch_file_then_the_environment(monkeypatch):
    monkeypatch.setenv("TWINFRAME_DASK_SCHEDULER", "tcp://10.0.0.9:8786")
    none, in_file = batch.BatchSettings(), batch.BatchSettings(workers=2, retries=3)
    assert batch.plan_for(8, none).address == "tcp://10.0.0.9:8786"
    assert batch.plan_for(8, in_file) == parallel.Plan("processes", workers=2, retries=3)
    assert batch.plan_for(8, in_file, cluster="local:4") == parallel.Plan("dask", workers=4, retries=3)
    assert batch.plan_for(8, in_file, workers=1, retries=0) == parallel.Plan("serial", workers=1, retries=0)
    monkeypatch.delenv("TWINFRAME_DASK_SCHEDULER")
    assert batch.plan_for(8, none).workers == min(8, parallel.cores())


# ---------------------------------------------------------------------- real processes

@pytest.fixture(scope="module")
def toy_env(tmp_path_factory, prefect_api):
    """PYTHONPATH so every process started from here knows the toybatch flow; a log and a hold file."""
    register()
    root = tmp_path_factory.mktemp("toybatch")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PYTHONPATH", os.pathsep.join([str(HOOK), str(REPO), os.environ.get("PYTHONPATH", "")]))
        mp.setenv("TOYBATCH_LOG", str(root / "log.txt"))
        mp.setenv("TOYBATCH_HOLD", str(root / "hold"))
        mp.delenv("TWINFRAME_DASK_SCHEDULER", raising=False)
        yield root


@pytest.fixture
def toy(toy_env, tmp_path):
    """A toybatch config, batch files of its items, and a store of the test's own; the log starts empty."""
    (toy_env / "log.txt").write_text("")
    (toy_env / "hold").unlink(missing_ok=True)
    (tmp_path / "toy.yaml").write_text("flow: toybatch\ntask: count\n")

    class Toy:
        root = tmp_path
        log = toy_env / "log.txt"
        hold = toy_env / "hold"
        store = tmp_path / "store"

        def batch(self, name: str, held: int = 0, ns=(1, 2, 3)) -> Path:
            lines = [f"  - {{config: toy.yaml, set: [stages.work.n={n}{', stages.work.hold=true' if n == held else ''}],"
                     f" label: item{n}}}" for n in ns]
            path = tmp_path / name
            path.write_text("runs:\n" + "\n".join(lines) + "\n")
            return path

        def pids_of(self, n: int) -> list[int]:
            return [pid for m, pid in computations(self.log) if m == n]

    return Toy()


def _kill_when_running(toy, n: int, times: int, after_records: int = 0):
    """A thread that SIGKILLs the process computing item n, `times` times, then lets it go."""
    def kill():
        for k in range(times):
            deadline = time.monotonic() + 120
            while len(toy.pids_of(n)) <= k and time.monotonic() < deadline:
                time.sleep(0.05)
            while k == 0 and len(list((toy.store / "runs").glob("*.json"))) < after_records \
                    and time.monotonic() < deadline:
                time.sleep(0.05)
            os.kill(toy.pids_of(n)[k], signal.SIGKILL)
        toy.hold.unlink(missing_ok=True)
    t = threading.Thread(target=kill, daemon=True)
    t.start()
    return t


def _rows(capsys) -> list[dict]:
    import json
    out = capsys.readouterr().out
    return json.loads(out[out.index("{"):])["runs"]


@pytest.mark.slow
def test_worker_processes_lose_only_what_a_killed_worker_held_and_a_rerun_resumes(toy, capsys):
    toy.hold.touch()
    path = toy.batch("b.yaml", held=1)
    killer = _kill_when_running(toy, 1, times=1, after_records=2)      # items 2 and 3 are done by then
    code = batch.run_batch(path, json_out=True, store_override=toy.store, quiet=True, workers=2, retries=1)
    killer.join(5)
    rows = _rows(capsys)
    assert code == 0, [(r["label"], r["status"], r["error"]) for r in rows]
    assert [r["status"] for r in rows] == ["ok", "ok", "ok"]
    first, second = toy.pids_of(1)
    assert first != second and rows[0]["worker"].endswith(f":{second}")       # re-run in a fresh process
    assert len(toy.pids_of(2)) == len(toy.pids_of(3)) == 1

    before = len(computations(toy.log))
    assert batch.run_batch(path, json_out=True, store_override=toy.store, quiet=True, workers=1) == 0
    assert [(r["ran"], r["cached"]) for r in _rows(capsys)] == [(0, 1)] * 3
    assert len(computations(toy.log)) == before


@pytest.mark.slow
def test_runs_with_every_stage_stored_run_here_and_only_the_rest_go_to_workers(toy, capsys):
    done = toy.batch("some.yaml", ns=(1, 2))
    assert batch.run_batch(done, json_out=True, store_override=toy.store, quiet=True, workers=1) == 0
    capsys.readouterr()
    path = toy.batch("all.yaml", ns=(1, 2, 3))
    assert batch.run_batch(path, json_out=True, store_override=toy.store, quiet=True, workers=2) == 0
    rows = _rows(capsys)
    here = f":{os.getpid()}"
    assert [r["worker"].endswith(here) for r in rows] == [True, True, False]     # item 3 computed in a worker
    assert [(r["ran"], r["cached"]) for r in rows] == [(0, 1), (0, 1), (1, 0)]
    assert batch.run_batch(path, json_out=True, store_override=toy.store, quiet=True, workers=2) == 0
    rows = _rows(capsys)
    assert all(r["worker"].endswith(here) for r in rows)                          # nothing to compute: no pool
    assert batch.nothing_to_compute(batch.read_batch(path)[0], str(toy.store), None) == {0, 1, 2}
    # Run a few at once in threads (the test's server is the local one), each is still a subflow of the
    # batch's flow run, each its own.
    assert batch.stored_at_once(os.environ["PREFECT_API_URL"]) == batch.STORED_AT_ONCE > 1
    assert sorted(_subflow_names_of_latest_batch("all")) == sorted(f"toy-{r['run_id']}" for r in rows)


def _subflow_names_of_latest_batch(name: str) -> list[str]:
    from prefect import get_client
    from prefect.client.schemas.filters import FlowRunFilter, TaskRunFilter
    from prefect.client.schemas.sorting import FlowRunSort

    with get_client(sync_client=True) as client:
        latest = client.read_flow_runs(flow_run_filter=FlowRunFilter(name={"any_": [name]}),
                                       sort=FlowRunSort.START_TIME_DESC, limit=1)[0]
        tracking = client.read_task_runs(task_run_filter=TaskRunFilter(flow_run_id={"any_": [latest.id]}))
        children = client.read_flow_runs(flow_run_filter=FlowRunFilter(
            parent_task_run_id={"any_": [t.id for t in tracking]}))
    return [c.name for c in children]


@pytest.mark.slow
def test_worker_processes_end_when_the_batch_process_is_killed(toy):
    toy.hold.touch()
    path = toy.batch("orphans.yaml", held=1, ns=(1, 2))
    (toy.root / "toy.yaml").write_text("flow: toybatch\ntask: count\nstages: {work: {hold: true}}\n")
    parent = subprocess.Popen([sys.executable, "-m", "twinframe.flows.cli.main", "batch", str(path), "--workers", "2",
                               "--store", str(toy.store), "--quiet"], cwd=REPO, start_new_session=True,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while len(computations(toy.log)) < 2 and time.monotonic() < deadline:    # both workers hold an item
            time.sleep(0.1)
        workers = [pid for _, pid in computations(toy.log)]
        assert len(workers) == 2, "the batch's workers did not start"
        parent.kill()                                                # no shutdown, no atexit: the OOM killer's way
        parent.wait()
        deadline = time.monotonic() + 15
        while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(_alive(pid) for pid in workers), "worker processes outlived the batch"
    finally:
        toy.hold.unlink(missing_ok=True)
        parent.kill()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:                                      # a zombie has ended; only its parent has not collected it
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except OSError:
        return True


@pytest.mark.slow
def test_a_local_dask_cluster_runs_the_items_in_its_own_worker_processes(toy, capsys):
    pytest.importorskip("distributed")
    path = toy.batch("local.yaml", ns=(1, 2, 3))
    code = batch.run_batch(path, json_out=True, store_override=toy.store, quiet=True, cluster="local:2")
    rows = _rows(capsys)
    assert code == 0, [(r["label"], r["status"], r["error"]) for r in rows]
    workers = {int(r["worker"].rsplit(":", 1)[1]) for r in rows}
    assert os.getpid() not in workers and 1 <= len(workers) <= 2
    assert sorted(n for n, _ in computations(toy.log)) == [1, 2, 3]          # each item computed once


# ---------------------------------------------------------------------- a Dask cluster on loopback

def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def dask_cluster(toy_env):
    """`dask scheduler` and two `dask worker` processes on 127.0.0.1, torn down after this module's tests."""
    pytest.importorskip("distributed")
    port = _free_port()
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    env = dict(os.environ, DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES="1",      # batch.retries = 1
               DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION="1.0")             # as the README says
    logs = open(toy_env / "dask.log", "wb")
    procs = [subprocess.Popen([*dask, "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              env=env, stdout=logs, stderr=logs, start_new_session=True)]
    address = f"tcp://127.0.0.1:{port}"
    for _ in range(2):
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
                                       "--nworkers", "1", "--no-dashboard", "--host", "127.0.0.1",
                                       "--preload", "twinframe.flows.batch"],            # as the README says
                                      env=env, cwd=toy_env, stdout=logs, stderr=logs, start_new_session=True))
    from distributed import Client
    with Client(address, timeout=60) as client:
        client.wait_for_workers(2, timeout=120)
    yield address
    for p in procs:
        os.killpg(p.pid, signal.SIGTERM)
    for p in procs:
        try:
            p.wait(20)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
    logs.close()


@pytest.mark.slow
def test_dask_cluster_retries_a_killed_item_once_then_reports_it_and_a_rerun_resumes(toy, dask_cluster, capsys):
    toy.hold.touch()
    path = toy.batch("b.yaml", held=1)
    killer = _kill_when_running(toy, 1, times=2)                         # killed on both workers it tried
    code = batch.run_batch(path, json_out=True, store_override=toy.store, quiet=True, cluster=dask_cluster)
    killer.join(5)
    rows = _rows(capsys)
    assert code == 1
    assert [r["status"] for r in rows] == ["failed", "ok", "ok"]
    assert "worker process running it died (KilledWorker)" in rows[0]["error"]
    assert "retried 1 time(s)" in rows[0]["error"] and "running the batch again resumes it" in rows[0]["error"]
    assert len(toy.pids_of(1)) == 2 and len(toy.pids_of(2)) == len(toy.pids_of(3)) == 1

    assert batch.run_batch(path, json_out=True, store_override=toy.store, quiet=True, cluster=dask_cluster) == 0
    rows = _rows(capsys)
    assert [(r["status"], r["ran"], r["cached"]) for r in rows] == [("ok", 1, 0), ("ok", 0, 1), ("ok", 0, 1)]
    assert len(toy.pids_of(1)) == 3 and len(toy.pids_of(2)) == 1


@pytest.mark.slow
def test_two_batches_on_one_store_at_once_compute_each_key_once(toy, dask_cluster):
    """Two `twinframe batch` processes, same items, same store, same cluster: the per-key lock decides."""
    path = toy.batch("b.yaml", ns=(1, 2, 3))
    text = path.read_text().replace("]", ", stages.work.sleep_s=0.3]")
    path.write_text(text)
    cmd = [sys.executable, "-m", "twinframe.flows.cli.main", "batch", str(path), "--cluster", dask_cluster,
           "--store", str(toy.store), "--quiet"]
    procs = [subprocess.Popen(cmd, env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    outs = [p.communicate(timeout=240) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    assert sorted(n for n, _ in computations(toy.log)) == [1, 2, 3]


_STALLED_POOL = """
from twinframe.flows.engine import prefect_env
prefect_env.configure("ephemeral")
from twinframe.flows.engine.parallel import Plan
with Plan("processes", workers=2).task_runner() as runner:
    # what a worker killed in the middle of sending a log line leaves behind: the queue's shared write
    # lock held for good, so Prefect's shutdown message cannot be sent
    runner._subprocess_message_queue._wlock.acquire()
print("left the pool", flush=True)
"""


@pytest.mark.slow
def test_a_batch_process_exits_after_a_killed_worker_left_the_message_queue_locked(tmp_path):
    r = subprocess.run([sys.executable, "-c", _STALLED_POOL], cwd=REPO, capture_output=True, text=True, timeout=90,
                       env=dict(os.environ, TWINFRAME_PREFECT_HOME=str(tmp_path)))
    assert r.returncode == 0 and "left the pool" in r.stdout, r.stderr[-2000:]


@pytest.mark.skipif(sys.platform == "win32", reason="no fork server on Windows: workers are spawned there")
def test_a_later_batch_that_reports_to_another_prefect_api_gets_fresh_worker_interpreters(monkeypatch):
    parallel.worker_context(2)                           # the fork server of this process, started now or before
    monkeypatch.setenv("PREFECT_API_URL", "http://127.0.0.1:9/api")
    assert parallel.worker_context(2).get_start_method() == "spawn"      # its workers would report to the old one


_FORKED_WORKER = """
import concurrent.futures, json, os, sys
from twinframe.flows.engine import parallel
ctx = parallel.worker_context(workers=2)
loaded = "[n for n, m in __import__('sys').modules.items() if type(m).__name__ != '_LazyModule']"   # run, not lazy
before = eval(loaded)
with concurrent.futures.ProcessPoolExecutor(1, mp_context=ctx) as pool:
    modules = pool.submit(eval, loaded).result(timeout=120)
    threads = pool.submit(os.getenv, "OMP_NUM_THREADS").result(timeout=60)
print(json.dumps({"start": ctx.get_start_method(), "modules": modules, "threads": threads, "here_before": before,
                  "here_after": os.environ.get("OMP_NUM_THREADS")}))
"""


@pytest.mark.slow
@pytest.mark.skipif(sys.platform == "win32", reason="no fork server on Windows: workers are spawned there")
def test_batch_workers_fork_from_a_server_that_already_imported_what_an_item_needs(tmp_path):
    import json
    env = {k: v for k, v in os.environ.items() if k != "OMP_NUM_THREADS"}
    r = subprocess.run([sys.executable, "-c", _FORKED_WORKER], cwd=REPO, capture_output=True, text=True, timeout=180,
                       env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    seen = json.loads(r.stdout)
    assert seen["start"] == "forkserver"
    assert {"open3d", "twinframe.flows.api", "prefect.task_engine"} <= set(seen["modules"])   # nothing left to import
    assert "open3d" not in seen["here_before"]                        # the batch process itself did not import it
    assert seen["threads"] == str(max(1, parallel.cores() // 2))       # each worker its share of the cores
    assert seen["here_after"] is None                                  # ...and the batch process keeps its own
