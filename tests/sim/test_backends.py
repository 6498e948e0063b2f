"""``sim.backends``: one seam for local processes and Ray; order, errors and cancel."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from functools import partial
from pathlib import Path

import pytest

from sim.backends import BackendConfig, BackendError, map_unordered
from tests.extras import require


def _square(x: int) -> int:
    return x * x


def _fail_on(bad: int, x: int) -> int:
    if x == bad:
        raise ValueError(f"job {x} failed")
    return x


@pytest.mark.parametrize("workers", [1, 2])
def test_local_backend_yields_every_index_once_with_its_result(workers: int) -> None:
    got = dict(map_unordered(_square, list(range(7)), config=BackendConfig(workers=workers)))
    assert got == {i: i * i for i in range(7)}


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failing_job_raises_its_own_error_in_the_driver(workers: int) -> None:
    with pytest.raises(ValueError, match="job 3 failed"):
        config = BackendConfig(workers=workers)
        list(map_unordered(partial(_fail_on, 3), list(range(5)), config=config))


def test_backend_config_rejects_unknown_names_and_a_stray_address() -> None:
    with pytest.raises(BackendError, match="expected one of"):
        BackendConfig(kind="dask")  # type: ignore[arg-type]
    with pytest.raises(BackendError, match="expected 'ray'"):
        BackendConfig(kind="local", ray_address="auto")


_CANCEL_SCRIPT = textwrap.dedent(
    """
    import os, signal, sys, time
    from pathlib import Path
    from sim.backends import BackendConfig, map_unordered

    def job(item):
        i, where = item
        if i == 0:
            return os.getpid()
        (Path(where) / f"started-{os.getpid()}").touch()
        while not (Path(where) / "never").exists():  # blocks until the test says stop (never)
            time.sleep(0.05)
        return os.getpid()

    if __name__ == "__main__":
        # Ctrl-C raises KeyboardInterrupt, as in a terminal, even when this test runs from a
        # background job (whose children inherit SIGINT ignored: then Python installs no handler)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        config = BackendConfig(kind=sys.argv[2], workers=2)
        try:
            for i, pid in map_unordered(job, [(i, sys.argv[1]) for i in range(4)], config=config):
                print(f"done {i} {pid}", flush=True)
        except KeyboardInterrupt:
            print("cancelled", flush=True)
            sys.exit(130)
    """
)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    return stat.exists() and stat.read_text().split()[2] != "Z"


@pytest.mark.parametrize("kind", ["local", "ray"])
def test_ctrl_c_stops_the_driver_and_every_running_job(kind: str, tmp_path: Path) -> None:
    if kind == "ray":
        require("ray", extra="ray")
    script = tmp_path / "cancel.py"
    script.write_text(_CANCEL_SCRIPT)
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[2])}
    err_log = (tmp_path / "stderr.txt").open("w")  # a file: a pipe could fill and block it
    proc = subprocess.Popen(
        [sys.executable, str(script), str(tmp_path), kind],
        stdout=subprocess.PIPE, stderr=err_log, text=True, env=env,
    )  # fmt: skip
    assert proc.stdout is not None
    for _ in range(1200):  # until a blocking job runs (Ray may take a while to start)
        if started := sorted(tmp_path.glob("started-*")):
            break
        subprocess.run(["sleep", "0.1"], check=True)
    workers = [int(p.name.split("-")[1]) for p in started]
    proc.send_signal(2)  # SIGINT, as Ctrl-C in a terminal
    rest, _ = proc.communicate(timeout=120)
    err_log.close()
    err = (tmp_path / "stderr.txt").read_text()[-3000:]
    assert proc.returncode == 130 and "cancelled" in rest, f"exit {proc.returncode}: {err}"
    assert "done 1" not in rest and "done 2" not in rest
    for _ in range(200):  # terminated workers may take a moment to be reaped
        if not any(_alive(p) for p in workers):
            break
        subprocess.run(["sleep", "0.1"], check=True)
    assert workers and not any(_alive(p) for p in workers)


def _pid(_: int) -> int:
    return os.getpid()


def test_a_session_keeps_one_pool_of_workers_for_every_batch() -> None:
    from sim.backends import backend_session

    config = BackendConfig(workers=2)
    with backend_session(config):
        pids = [p for _ in range(3) for _, p in map_unordered(_pid, list(range(6)), config=config)]
    assert len(set(pids)) <= 2 and os.getpid() not in pids
    apart = [p for _ in range(2) for _, p in map_unordered(_pid, list(range(6)), config=config)]
    assert not set(apart) & set(pids)  # outside a session each batch has its own processes
