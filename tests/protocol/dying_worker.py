"""A worker for the executor tests, importable by spawned processes: it squares numbers, and
its process dies (as an out-of-memory kill would end it) on the task 2."""

import os


class DyingWorker:
    def run(self, task, emit):
        if task == 2:
            os._exit(9)
        return task * task

    def close(self):
        pass


def make_dying_worker():
    return DyingWorker()


class SleepingWorker:
    """Writes its process id into the folder `RGBGRASP_TEST_PID_DIR` names, then sleeps on
    every task: a worker whose parent will be killed under it."""

    def __init__(self):
        folder = os.environ["RGBGRASP_TEST_PID_DIR"]
        with open(os.path.join(folder, str(os.getpid())), "w"):
            pass

    def run(self, task, emit):
        import time

        time.sleep(60)
        return task

    def close(self):
        pass


def make_sleeping_worker():
    return SleepingWorker()
