"""Where two runs of the same rounds part: the first differing attempt and its stage."""

from __future__ import annotations

from rgbgrasp_env.protocol.compare import compare_rounds, first_difference


def _line(round_index: int, attempt: int, **fields) -> dict:
    line = {
        "method": "m", "scene": "pile", "materials": "mixed", "trajectory": "approach",
        "round": round_index, "seed": round_index, "attempt": attempt, "grasp_pose": [0.4] * 7,
        "width": 0.05, "score": 0.9, "num_points": 100, "num_grasps": 3, "outcome": "success",
        "failure_reason": "", "grasped_object": "box", "depth_rmse_m": 0.01,
        "timing": {"detect_s": 1.0},
    }  # fmt: skip
    return {**line, **fields}


def test_times_do_not_count_and_the_earliest_stage_names_the_difference():
    assert first_difference(_line(0, 0), _line(0, 0, timing={"detect_s": 9.0})) is None
    assert first_difference(_line(0, 0), _line(0, 0, outcome="failure")) == "outcome"
    assert first_difference(_line(0, 0), _line(0, 0, score=0.1, outcome="failure")) == "grasp"
    changed = _line(0, 0, num_points=99, depth_rmse_m=0.02)
    assert first_difference(_line(0, 0), changed) == "observation"


def test_rounds_are_compared_attempt_by_attempt():
    reference = [_line(0, 0), _line(0, 1), _line(1, 0), _line(1, 1), _line(2, 0)]
    rerun = [_line(0, 0), _line(0, 1), _line(1, 0), _line(1, 1, num_points=7), _line(3, 0)]
    rows = compare_rounds(reference, rerun)
    assert [(r["round"], r["identical"]) for r in rows] == [(0, True), (1, False)]
    assert (rows[1]["first_different_attempt"], rows[1]["first_different_stage"]) == (1, "cloud")
    shorter = compare_rounds([_line(0, 0), _line(0, 1)], [_line(0, 0)])
    assert shorter[0]["first_different_attempt"] == 1 and not shorter[0]["identical"]


def test_every_session_of_a_run_directory_records_its_install(tmp_path):
    import json

    from rgbgrasp_env.protocol.config import ProtocolConfig, method_spec
    from rgbgrasp_env.protocol.run_dir import open_run_dir

    config = ProtocolConfig(policies=(method_spec("gt-depth"),), rounds=1)
    open_run_dir(config, tmp_path)
    open_run_dir(config, tmp_path)  # a resume
    sessions = [json.loads(x) for x in (tmp_path / "sessions.jsonl").read_text().splitlines()]
    assert len(sessions) == 2
    assert sessions[0]["packages"]["mujoco"] and sessions[0]["packages"]["numpy"]
    assert "machine" in sessions[0] and "mujoco_gl" in sessions[0]


def test_a_worker_process_that_dies_reports_its_tasks_as_failed():
    from rgbgrasp_env.protocol.executors import run_tasks
    from tests.protocol.dying_worker import make_dying_worker

    done, failed = {}, []

    class Handler:
        def on_event(self, kind, payload):
            pass

        def on_done(self, task, result):
            done[task] = result

        def on_error(self, task, traceback):
            failed.append(task)

    tasks = list(range(6))
    run_tasks(make_dying_worker, tasks, Handler(), workers=2)
    assert 2 in failed  # never silently lost
    assert sorted([*done, *failed]) == tasks  # every task is accounted for, once
    assert all(done[t] == t * t for t in done)


def test_workers_end_when_their_parent_is_killed(tmp_path):
    # A parent killed by SIGKILL (or SIGTERM without a handler) runs no clean-up: its workers
    # must notice by themselves, not compute on for nobody.
    import os
    import signal
    import subprocess
    import sys
    import textwrap
    import time

    script = textwrap.dedent(
        """
        from rgbgrasp_env.protocol.executors import run_tasks
        from tests.protocol.dying_worker import make_sleeping_worker

        class Handler:
            def on_event(self, kind, payload): pass
            def on_done(self, task, result): pass
            def on_error(self, task, traceback): pass

        run_tasks(make_sleeping_worker, [0, 1], Handler(), workers=2)
        """
    )
    env = {**os.environ, "RGBGRASP_TEST_PID_DIR": str(tmp_path)}
    parent = subprocess.Popen([sys.executable, "-c", script], env=env, cwd=os.getcwd())
    try:
        deadline = time.monotonic() + 60
        while len(list(tmp_path.iterdir())) < 2 and time.monotonic() < deadline:
            time.sleep(0.2)
        pids = [int(p.name) for p in tmp_path.iterdir()]
        assert len(pids) == 2, "the workers did not start"
    finally:
        parent.send_signal(signal.SIGKILL)
        parent.wait()

    def alive(pid: int) -> bool:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        with open(f"/proc/{pid}/stat") as f:  # a zombie has ended
            return f.read().split(")")[-1].split()[0] != "Z"

    deadline = time.monotonic() + 20
    while any(alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(alive(p) for p in pids)
