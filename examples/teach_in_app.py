"""Teach the bimanual insertion through the app's own API, as a person at the page would.

Starts the real app in-process (no 3D view), records three space-mouse and three kinesthetic
demonstrations of the bimanual insertion by steering the bracket the way a user does (twists over
``/ws/control``, a drag target for kinesthetic mode), trains EnBIP on joint angles only (kinesthetic
F/T holds the teacher's hand force, so it is left out), runs the policy, pushes the UR5 gripper
mid-run and prints the phase trace and the outcome.

    python examples/teach_in_app.py [--data DIR] [--push-n 5]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
from fastapi.testclient import TestClient

from server.app import create_app
from server.settings import ServerSettings

TWIST_HZ = 50.0
"""Rate at which the 'user' sends twists / drag targets [Hz]."""


def _waypoints(world) -> list[np.ndarray]:
    """Bracket targets a person aims for: above the pegs, then seated (world frame) [m]."""
    L = world.scene.layout
    above = np.array([*L.fixture_xy, L.peg_tip_z_m + 0.03])
    seat = np.array([*L.fixture_xy, L.seated_z_m - 0.004])
    return [above, seat]


def _rot(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion wxyz."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def record(client: TestClient, mode: str, seed: int, *, seconds: float = 14.0) -> int:
    """Record one demonstration in ``mode`` ("space_mouse" or "kinesthetic"); returns its id."""
    session = client.app.state.bm.session
    client.post("/api/reset", json={"seed": seed})
    with client.websocket_connect("/ws/control") as ws:
        json.loads(ws.receive_text())
        ws.send_text(json.dumps({"type": "claim"}))
        ws.send_text(json.dumps({"type": "mode", "mode": mode}))
        time.sleep(0.2)
        targets = _waypoints(session.world)
        assert client.post("/api/recording/start", json={"operator": "P01"}).status_code == 200
        k, t_end = 0, time.monotonic() + seconds
        while time.monotonic() < t_end:
            frame = session.latest()
            p, q = np.asarray(frame.bracket[:3]), np.asarray(frame.bracket[3:])
            err = targets[k] - p
            lateral = float(np.linalg.norm(err[:2]))
            if k == 0 and lateral < 0.002 and abs(err[2]) < 0.008:
                k = 1  # aligned above the pegs: go down
            if k == 1 and lateral > 0.002:
                err[2] = 0.0  # re-align before pushing down, as a person would
            if mode == "space_mouse":
                v_w = np.clip(1.5 * err, -0.05, 0.05)
                v_b = _rot(q).T @ v_w
                ws.send_text(json.dumps({"type": "twist", "v": [*v_b.tolist(), 0, 0, 0]}))
            else:  # hold the bracket level while pulling it along
                step = np.clip(err, -0.06, 0.06)
                pose = [*(p + step).tolist(), 1.0, 0.0, 0.0, 0.0]
                ws.send_text(json.dumps({"type": "drag", "pose": pose}))
            time.sleep(1.0 / TWIST_HZ)
            if k == 1 and frame.inserted:
                break
        if mode == "kinesthetic":
            ws.send_text(json.dumps({"type": "drag", "pose": None}))
        r = client.post("/api/recording/stop")
        ws.send_text(json.dumps({"type": "mode", "mode": "idle"}))
    r.raise_for_status()
    demo = r.json()
    print(f"  {mode:12s} demo {demo['id']}: {demo['n_samples']} samples, inserted={frame.inserted}")
    return demo["id"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--data", type=Path, default=None, help="data folder (default: a temp dir)")
    ap.add_argument("--push-n", type=float, default=5.0, help="push on the UR5 gripper [N]")
    ap.add_argument(
        "--obstruct-s", type=float, default=0.0, help="block the bracket for this long from t=5 s"
    )
    ap.add_argument("--space-mouse", type=int, default=3, help="space-mouse demos to record")
    ap.add_argument("--kinesthetic", type=int, default=3, help="kinesthetic demos to record")
    args = ap.parse_args()
    data = args.data or Path(tempfile.mkdtemp(prefix="bimanual-teach-"))
    settings = ServerSettings(data_dir=data, scene="bimanual", ui=False, spacemouse="off")
    with TestClient(create_app(settings)) as client:
        n_sm, n_k = args.space_mouse, args.kinesthetic
        print(f"recording {n_sm} space-mouse + {n_k} kinesthetic demonstrations (real time)...")
        ids = [record(client, "space_mouse", 1 + i) for i in range(n_sm)]
        ids += [record(client, "kinesthetic", 1 + n_sm + i, seconds=20.0) for i in range(n_k)]
        job = client.post(
            "/api/models", json={"kind": "enbip", "demo_ids": ids, "observe": ["joints"]}
        ).json()
        while (status := client.get(f"/api/jobs/{job['job_id']}").json())["status"] not in (
            "done",
            "failed",
        ):
            time.sleep(0.2)
        if status["status"] != "done":
            print(f"training failed: {status.get('error')}")
            return 1
        session = client.app.state.bm.session
        client.post("/api/reset", json={"seed": 7})
        run = client.post("/api/runs", json={"model_id": status["model_id"]}).json()
        trace: list[tuple[float, float, float]] = []
        t0, pushed, obstructed = time.monotonic(), False, False
        while time.monotonic() - t0 < 30.0:
            f = session.latest()
            if f.phase_mean is not None:
                trace.append((time.monotonic() - t0, f.phase_mean, f.phase_var or 0.0))
            if not pushed and time.monotonic() - t0 > 3.0:
                client.post(
                    "/api/disturbance/push",
                    json={"target": "ur5_gripper", "force_n": args.push_n, "duration_s": 1.5},
                )
                pushed = True
            t_run = time.monotonic() - t0
            if args.obstruct_s > 0 and 5.0 < t_run < 5.0 + args.obstruct_s and not obstructed:
                client.post("/api/disturbance/obstruction", json={"enabled": True})
                obstructed = True
            elif obstructed and t_run >= 5.0 + args.obstruct_s:
                client.post("/api/disturbance/obstruction", json={"enabled": False})
                obstructed = False
            runs = client.get("/api/runs").json()
            if runs and runs[-1]["id"] == run["id"] and runs[-1]["stopped"] is not None:
                break
            time.sleep(0.1)
        final = client.get("/api/runs").json()[-1]
    for t, m, v in trace[:: max(1, len(trace) // 15)]:
        print(f"  t={t:5.1f} s  phase={m:.3f} ± {2 * np.sqrt(v):.3f}")
    print(f"outcome: {final.get('outcome')} success={final.get('success')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
