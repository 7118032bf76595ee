"""The progress of a long run: a tqdm bar of rounds done out of all rounds (the rounds done before
a resume included), the running success and declutter rates over every committed round, the
time left, and one printed line per finished round."""

from __future__ import annotations

import sys
import time
from collections import Counter
from collections.abc import Sequence

from tqdm import tqdm


class Progress:
    """Rounds done, running SR/DR, and time left, for `total` rounds to run now after
    `done_before` committed ones (`before`: their lines, so the rates count them).

    `parallel` is how many rounds run at once. With `methods` (the method of each round to
    run), the time left is the rounds still to run, each at the mean seconds of the finished
    rounds of its method (committed ones included), over `parallel`: a NeRF method's rounds
    take many times a depth method's, so one mean over all rounds misjudges what is left. A
    method with no finished round yet but finished attempts (`attempt`: the workers send each
    attempt's line as it ends) counts at its mean attempt's seconds times the mean attempts
    of a finished round, not at the slowest finished method's mean (which, while only depth
    methods have finished rounds, prices a NeRF method's rounds far too low). A method with
    neither counts at the slowest method's mean (a guess until its first attempt ends).
    Without `methods`, every round counts alike; when one finishes, the others are on average
    half-way through theirs, and the estimate counts that work, so it is not twice too high
    early with two workers. The bar shows only on a terminal (`disable=None`); the line per
    round is always printed.
    """

    def __init__(
        self,
        total: int,
        done_before: int = 0,
        parallel: int = 1,
        before: Sequence[dict] = (),
        bar: bool = True,
        methods: Sequence[str] | None = None,
    ) -> None:
        self.total, self.done_before, self.parallel = total, done_before, max(parallel, 1)
        self.done = 0
        self.successes = sum(r["successes"] for r in before)
        self.attempts = sum(r["attempts"] for r in before)
        self.removed = sum(r["removed"] for r in before)
        self.objects = sum(r["objects"] for r in before)
        self.start = time.perf_counter()
        self.to_run = Counter(methods) if methods is not None else None
        self.seconds: dict[str, list[float]] = {}
        self.attempt_seconds: dict[str, list[float]] = {}
        for r in before:
            if r.get("wall_s") is not None and "method" in r:
                self.seconds.setdefault(r["method"], []).append(float(r["wall_s"]))
        self.bar = tqdm(
            total=done_before + total,
            initial=done_before,
            unit="round",
            dynamic_ncols=True,
            disable=None if bar else True,
            file=sys.stderr,
            bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} rounds [{elapsed}{postfix}]",
        )
        self._postfix()

    def seconds_left(self, elapsed: float) -> float:
        """Estimated seconds until all `total` rounds are done, after `elapsed` seconds."""
        if self.to_run is not None and self.seconds:
            means = {m: sum(t) / len(t) for m, t in self.seconds.items()}
            slowest = max(means.values())
            rounds = self.done_before + self.done
            attempts_per_round = self.attempts / rounds if rounds else 0.0
            for m, t in self.attempt_seconds.items():
                if m not in means and attempts_per_round > 0:
                    means[m] = sum(t) / len(t) * attempts_per_round
            work = sum(n * means.get(m, slowest) for m, n in self.to_run.items() if n > 0)
            return work / self.parallel
        in_flight = min(self.parallel - 1, self.total - self.done)
        work = self.done + 0.5 * in_flight
        return (self.total - work) * elapsed / work

    def rates(self) -> tuple[float, float]:
        """Running (SR, DR) over every committed round."""
        return self.successes / max(self.attempts, 1), self.removed / max(self.objects, 1)

    def attempt(self, line: dict) -> None:
        """An attempt ended (its line, with the seconds of its parts under "timing" as
        "<part>_s"; other entries there, such as a reused fit's flag, are no seconds). The first
        attempt of a method with no finished round prints a line with the time left it gives:
        until then the estimate priced that method's rounds at another method's, and a slow
        method's first round can run for minutes before any round line comes."""
        timing = line.get("timing")
        method = line.get("method")
        if not timing or method is None:
            return
        seconds = sum(float(v) for k, v in timing.items() if k.endswith("_s") and v is not None)
        self.attempt_seconds.setdefault(method, []).append(seconds)
        if not self.done:
            return
        self._postfix()  # the bar's time left, between the rounds' lines
        if self.to_run is not None and method not in self.seconds:
            if len(self.attempt_seconds[method]) == 1:
                left = self.seconds_left(time.perf_counter() - self.start)
                tqdm.write(
                    f"[{self.done_before + self.done}/{self.done_before + self.total}] "
                    f"{method}: its first attempt took {seconds:.0f} s | ~{left:.0f} s left",
                    file=sys.stdout,
                )
                sys.stdout.flush()

    def round(self, line: dict) -> None:
        """A round was committed: count it, print its line, move the bar."""
        self.done += 1
        if self.to_run is not None:
            self.to_run[line["method"]] -= 1
            if line.get("wall_s") is not None:
                self.seconds.setdefault(line["method"], []).append(float(line["wall_s"]))
        self.successes += line["successes"]
        self.attempts += line["attempts"]
        self.removed += line["removed"]
        self.objects += line["objects"]
        elapsed = time.perf_counter() - self.start
        sr, dr = self.rates()
        tqdm.write(
            f"[{self.done_before + self.done}/{self.done_before + self.total}] "
            f"{line['method']} {line['scene']} {line['materials']} {line['trajectory']} "
            f"seed {line['seed']}: {line['successes']}/{line['attempts']} grasps, "
            f"{line['removed']}/{line['objects']} removed ({line['end']}) | running SR "
            f"{sr:.0%} DR {dr:.0%} | {elapsed:.0f} s, ~{self.seconds_left(elapsed):.0f} s left",
            file=sys.stdout,
        )
        sys.stdout.flush()
        self.bar.update(1)
        self._postfix()

    def _postfix(self) -> None:
        sr, dr = self.rates()
        parts = [f"SR {sr:.0%}", f"DR {dr:.0%}"] if self.done_before + self.done else []
        if self.done:
            left = self.seconds_left(time.perf_counter() - self.start)
            parts.append(f"~{duration_text(left)} left")
        self.bar.set_postfix_str(", ".join(parts), refresh=True)  # tqdm puts ", " before it

    def close(self) -> None:
        self.bar.close()


def duration_text(seconds: float) -> str:
    """'42 s', '12 min', '3.5 h'."""
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 2 * 3600:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"
