"""Episodes in lockstep: `batch` envs in this process, the act calls of their episodes answered
together (eval.batch).

A LockstepRunner keeps `batch` episodes running, one env each; when one ends, its env starts the
next seed. At every round it asks the act_fns of all running episodes at once: act_fns that
share a `batch` callable (see BatchedActFn) are answered by one call of it, e.g. one forward
pass of a policy over the observation histories of B episodes (wam.evaluate.actors.LivePolicy);
any other act_fn (an expert, a test stub) is called alone, as in wam.sim.rollout. On a CPU a
diffusion policy's 100 denoising steps cost several times less per episode in a batch than
alone (benchmarks/eval_lockstep.py: DP 4.3x the episodes per minute at B = 10, 7.8x at 25).

What it changes: nothing about the starts (episode i from env.reset(seeds[i]), results in the
order of `seeds`, independent of the slot that ran it: an act_fn answered alone gives the
episodes of one at a time exactly). A policy's batched forward pass rounds differently from
B passes of one (1e-7 here), and the simulator can make millimetres of that within a few
steps (a gripper command near its threshold, a contact), so a deterministic policy's episodes
are the same only to that; a policy that samples draws one noise tensor per batched call, so
its episodes draw other samples than one at a time would, from the same distribution (as with
eval.workers > 1, where each worker draws its own).
Episodes interleave, so a policy with per-episode state (one that overrides Policy.reset)
cannot run in lockstep (wam.evaluate.closed_loop refuses it). A batched call that raises, or
returns other than one chunk per episode, is asked again one episode at a time, with a warning.
"""

from __future__ import annotations

import contextlib
import warnings
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, cast

from wam.sim.rollout import ActFn, ActorFactory, ChunkError, Episode, EpisodeJob, EpisodeResult, Obs

BatchFn = Callable[[list[Any]], Any]  # prepared inputs of B episodes -> (B, H, A) chunks


class BatchedActFn(Protocol):
    """An act_fn whose calls can join a batch: the act_fns of a round whose `batch` is the same
    (hashable) callable are answered by one `batch([fn.prepare(history) for each episode])`;
    `batch` may be None (this act_fn is called alone). Calling it is the batch of one. A
    batched chunk is recorded as the steps' actions: `labels` (wam.sim.rollout) is for act_fns
    called alone."""

    batch: BatchFn | None

    def prepare(self, history: Obs) -> Any: ...

    def __call__(self, history: Obs) -> Any: ...


@dataclass
class _Slot:
    """One env and the episode it runs: `index` into the runner's seeds, its act_fn."""

    env: Any
    index: int
    act: ActFn
    episode: Episode


class LockstepRunner:
    """Runs a job's episodes `batch` at a time in this process (the interface of
    wam.sim.rollout.EpisodeRunner's `map`); a context manager that holds its envs."""

    workers = 1  # one process: the policy runs here (wam.evaluate.closed_loop.PolicyEvaluator)

    def __init__(self, job: EpisodeJob, batch: int):
        if batch < 1:
            raise ValueError(f"LockstepRunner: batch must be >= 1, got {batch}")
        self.job, self.batch = job, int(batch)
        self._envs: list[Any] = []
        self._close = contextlib.ExitStack()

    def __enter__(self) -> LockstepRunner:
        envs: list[Any] = []
        with contextlib.ExitStack() as closing:  # an env that fails to build closes those before it
            for _ in range(self.batch):
                envs.append(self.job.make_env())
                closing.callback(envs[-1].close)
            self._close = closing.pop_all()
        self._envs = envs
        return self

    def __exit__(self, *exc: Any) -> None:
        self._envs = []
        self._close.close()  # every env, even if one raises on closing

    def map(self, seeds: Sequence[int], video_first: bool, factory: ActorFactory | None) -> list[EpisodeResult]:
        """EpisodeResults in the order of `seeds`; the first episode recorded as video if asked."""
        if not self._envs:
            raise RuntimeError("LockstepRunner.map outside its `with` block: it has no envs")
        make_actor = self.job.actor_factory(factory)
        pending = deque(enumerate(seeds))
        results: list[EpisodeResult | None] = [None] * len(seeds)

        def start(env: Any) -> _Slot:
            index, seed = pending.popleft()
            act, episode = self.job.start(env, seed, video_first and index == 0, make_actor)
            return _Slot(env, index, act, episode)

        running = [start(env) for env in self._envs[: len(pending)]]
        while running:
            ask_round(running)
            still = []
            for slot in running:
                if not slot.episode.done:
                    still.append(slot)
                    continue
                results[slot.index] = slot.episode.result()
                if pending:
                    still.append(start(slot.env))
            running = still
        assert all(r is not None for r in results)  # every seed ran to its end
        return results  # type: ignore[return-value]


def ask_round(slots: list[_Slot]) -> None:
    """One chunk for every slot's episode: batched where their act_fns share a `batch`."""
    groups: dict[BatchFn | None, list[_Slot]] = {}
    for slot in slots:
        groups.setdefault(getattr(slot.act, "batch", None), []).append(slot)
    for batch, members in groups.items():
        if batch is None:
            for slot in members:
                slot.episode.step(slot.act)
        else:
            _ask_batch(batch, members)


def _ask_batch(batch: BatchFn, slots: list[_Slot]) -> None:
    """One `batch` call for `slots`. If it raises or answers other than one chunk per episode,
    each episode is asked alone instead (a warning says why), so only a fault that also happens
    one at a time fails an episode (a batch too large for the device's memory does not)."""
    asked, inputs = [], []
    for slot in slots:
        try:
            inputs.append(cast(BatchedActFn, slot.act).prepare(slot.episode.view()))
            asked.append(slot)
        except Exception as exc:  # this episode's input could not be built: it alone fails
            slot.episode.fail(exc)
    if not asked:
        return
    try:
        chunks = batch(inputs)
        if len(chunks) != len(asked):
            raise ChunkError(f"it returned {len(chunks)} chunks")
    except Exception as exc:
        warnings.warn(
            f"a batched act call for {len(asked)} episodes failed ({type(exc).__name__}: {exc}); "
            "asking each episode alone",
            RuntimeWarning,
            stacklevel=2,
        )
        for slot in asked:
            slot.episode.step(slot.act)
        return
    for slot, chunk in zip(asked, chunks):
        slot.episode.act(chunk)  # a batched act_fn's chunk is what its steps record (no labels)
