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
