"""Runs of ticks with no Python in them: the common path of an unrecorded graph-world run.

:class:`TickSegments` plays an episode's ticks of one swarm in as few calls of the compiled
:func:`~edlc.experiment.tick_kernel.run_ticks` as it can: one call runs every tick until a
teacher may plan (``dp-black`` every 10 ticks, :meth:`~edlc.teachers.base.SteadyTeacher.
quiet_ticks`) or the episode ends. Python acts only there: the teachers begin the first tick
(a plan is published as :meth:`~edlc.teachers.school.School.begin_tick` publishes it), and after
the call they learn the samples handed in (:meth:`~edlc.teachers.base.Teacher.learn`, in the
order they came), get their students' earnings back and count the ticks they did not see. The
results are those of :meth:`~edlc.experiment.loop.Simulation._tick` tick by tick, bit for bit
(``tests/experiment/test_segments.py`` compares whole runs and every piece of state).

:func:`segments_for` says which runs can take it: every swarm on the compiled graph engine, over
a perfect channel, with built-in teachers (:class:`~edlc.teachers.base.SteadyTeacher`) that no two
swarms share; and the run unrecorded, with no hook at every tick (a fork) and no trace. The
others play tick by tick.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from edlc.codes import MessageKind
from edlc.experiment.parts import Step
from edlc.experiment.threads import parallel_tree
from edlc.experiment.tick_kernel import DONE, GROW_LOG, GROW_SAMPLES, run_ticks
from edlc.sim.rescue.compiled import CompiledRescue
from edlc.sim.rescue.kernels import blocks_for
from edlc.sim.rescue.samples import Samples
from edlc.teachers.base import SteadyTeacher
from edlc.teachers.offers import MIN_RATE
from edlc.teachers.school_state import BASELINE_RATE, TRUST_RANGE

if TYPE_CHECKING:  # pragma: no cover - typing only
    from edlc.experiment.parts import Swarm
    from edlc.experiment.recording import RunRecorder
    from edlc.record._topics import Entry

__all__ = ["LOG_ROWS", "RECORD_ROWS", "RECORD_WINDOW", "TickSegments", "play_ticks", "segments_for",
           "why_not_segments"]  # fmt: skip

_PLAN = int(MessageKind.PLAN)

RECORD_WINDOW = 64
"""A recorded run keeps at most this many ticks before it writes them."""
LOG_ROWS = 1 << 20
"""An unrecorded run's hand-in log stops doubling at about this many rows (32 MB): beyond it,
the teachers learn what it holds whenever it is full (a large swarm hands in about 10,000
samples a tick, so that is about every hundred ticks)."""
RECORD_ROWS = 1 << 21
"""... and room for at most about this many reward events (a window of the largest swarms is
shorter)."""


def why_not_segments(swarms: list[Swarm]) -> str | None:
    """Why these swarms cannot play in segments (``None``: they can)."""
    seen: set[int] = set()
    for swarm in swarms:
        school = swarm.school
        if type(swarm.ticker) is not CompiledRescue:
            return f"swarm {swarm.index} is not on the compiled graph engine"
        if swarm.tracer is not None:
            return "the run records /xbt/trace"
        if not school.channel.perfect:
            return f"swarm {swarm.index}'s channel is not perfect"
        for teacher in school.teachers:
            if not isinstance(teacher, SteadyTeacher):
                return f"teacher {teacher.name!r} is not a built-in teacher"
            if id(teacher) in seen:
                return f"teacher {teacher.name!r} teaches two swarms"
            seen.add(id(teacher))
    return None


def segments_for(swarms: list[Swarm], *, recording: bool = False) -> list[TickSegments] | None:
    """One :class:`TickSegments` per swarm, or ``None`` if they must play tick by tick."""
    if why_not_segments(swarms) is not None:
        return None
    return [TickSegments(swarm, recording=recording) for swarm in swarms]


def play_ticks(
    parts: list[TickSegments], first: int, stop: int, episode: int, rec: RunRecorder | None
) -> None:
    """Play ticks ``first .. stop - 1`` of every swarm in segments (recorded to ``rec``).

    The swarms go in step: each segment ends where a teacher of any swarm may plan, and a
    recorded run writes its ticks in windows, each tick's topics swarm by swarm as the
    tick-by-tick loop writes them.
    """
    tick = first
    window = 0  # (known after the first begin: the record buffers fit the graph)
    held, held_from = 0, first  # ticks recorded and not written yet, from this tick
    while tick < stop:
        end = min([part.begin(tick, stop) for part in parts])
        if not window:
            window = min(part.window for part in parts)
        if rec is None:
            for part in parts:
                part.run(tick, end)
        else:  # windows of ticks go on across segments (the teachers' plans between them)
            at = tick
            while at < end:
                until = min(end, at + window - held)
                for part in parts:
                    part.run(at, until)
                held, at = held + until - at, until
                if held == window:
                    _write(parts, rec, held_from, held, episode)
                    held, held_from = 0, at
        for part in parts:
            part.finish(tick, end)  # (the teachers learn their samples: they may plan next)
        tick = end
    if held:
        _write(parts, rec, held_from, held, episode)


def _write(parts: list[TickSegments], rec: RunRecorder | None, first: int, n: int,
           episode: int) -> None:  # fmt: skip
    """Write the ``n`` ticks the swarms hold from ``first`` (in bulk where the recorder can)."""
    assert rec is not None
    if rec.can_batch() and all(part.swarm.tracer is None for part in parts):
        _write_batch(parts, rec, first, n, episode)
    else:
        for k in range(n):
            for part in parts:
                part.write(rec, first + k, k, episode)
    for part in parts:
        part.written()


def _write_batch(
    parts: list[TickSegments], rec: RunRecorder, first: int, n: int, episode: int
) -> None:
    """Write ticks ``first .. first + n - 1`` of every swarm, in the tick loop's order, at once.

    Each swarm's state, poses, reward events, messages and hand-ins of all the ticks are encoded
    in one compiled call per topic (:meth:`~edlc.record.Recorder.tick_batch`,
    ``messages_batch``, ``samples_batch``), and everything goes to the file in one
    :meth:`~edlc.record.Recorder.emit_batch`: the bytes of the per-tick methods.
    """
    topics = [
        (part.dense(rec, first, n, episode), part.messages(rec, first, n, episode),
         part.samples(rec, first, n, episode))
        for part in parts
    ]  # fmt: skip
    entries: list[Entry] = []
    for k in range(n):
        for dense, messages, samples in topics:
            entries += dense[k]
            message = messages[k]
            if message is not None:
                entries.append(message)
            entries += samples[k]
    rec.rec.emit_batch(entries)


def _regrown(column: np.ndarray, fill: int, room: int) -> np.ndarray:
    """``column`` with room for ``room`` rows, its first ``fill`` kept (the rest never read)."""
    grown = np.empty(room, column.dtype)
    grown[:fill] = column[:fill]
    return grown


class TickSegments:
    """The ticks of one swarm in compiled segments (see the module).

    Args:
        swarm: A swarm that :func:`why_not_segments` accepts.
        recording: Keep what each tick writes (:class:`~edlc.experiment.tick_kernel.
            TickRecords`), in windows of :attr:`window` ticks.
    """

    def __init__(self, swarm: Swarm, *, recording: bool = False) -> None:
        self.swarm = swarm
        school, robots = swarm.school, swarm.robots
        n, n_t = robots.n_robots, len(school.teachers)
        self.teachers: list[SteadyTeacher] = list(school.teachers)
        self.recording = recording
        self._reports = np.zeros((n, n_t), np.int64)
        self._visitors = np.zeros(n, np.int64)
        self._n_obs = np.zeros(1, np.int64)
        self._deciding = np.zeros(n, np.int32)
        self._terms = (
            np.zeros(n_t), np.zeros(n_t), np.zeros(n_t), np.zeros(n_t), np.ones(n_t),
            np.zeros(n_t, np.int64), np.zeros(n_t), np.zeros(n_t), np.zeros(n_t), np.zeros(n_t),
        )  # fmt: skip
        self._log_fill = np.zeros(1, np.int64)
        self._log = self._log_arrays(1024)
        self._learned = 0  # (recorded: the log's rows the teachers have learned)
        self.window = 1
        self._records = self._record_arrays(0, 1, 1, 1)
        self._message_strings: tuple[str, ...] | None = None
        self._per_robot = 0
        self.parallel = parallel_tree(n)
        """Whether the tree runs in parallel blocks (:mod:`~edlc.experiment.threads`)."""
        self._blocks = blocks_for(n, 0)

    @staticmethod
    def _log_arrays(room: int) -> tuple[np.ndarray, ...]:
        return (
            np.zeros(room, np.int64), np.zeros(room, np.int32), np.zeros(room, np.int32),
            np.zeros(room), np.zeros(room, bool), np.zeros(room, np.int32),
            np.zeros(room, np.int32),
        )  # fmt: skip

    def _record_arrays(self, window: int, n: int, events: int, messages: int) -> tuple:
        """:class:`~edlc.experiment.tick_kernel.TickRecords` for ``window`` ticks (0: none)."""
        w = max(window, 1)
        return (
            window > 0, np.zeros(1, np.int64),
            np.zeros((w, n), np.int32), np.zeros((w, n), np.int32), np.zeros((w, n), bool),
            np.zeros((w, n), np.int8), np.zeros((w, n)), np.zeros((w, n), np.int32),
            np.zeros(w + 1, np.int64), np.zeros(events, np.int32), np.zeros(events, np.int8),
            np.zeros(events), np.zeros(w + 1, np.int64), np.zeros(messages, np.int8),
            np.zeros(messages, np.int64), np.zeros(messages, np.int64),
            np.zeros(messages, np.int64), np.zeros(messages, np.int64),
            np.zeros(messages, bool), np.zeros(messages), np.zeros(messages),
            np.zeros(messages, np.int64), np.zeros(w + 1, np.int64),
        )  # fmt: skip

    def _fit_records(self, per_robot: int) -> None:
        """Record buffers for a window of ticks that always fits (sized for the graph's degree)."""
        if not self.recording or per_robot == self._per_robot:
            return
        self._per_robot = per_robot
        n, n_t = self.swarm.robots.n_robots, len(self.teachers)
        self.window = max(1, min(RECORD_WINDOW, RECORD_ROWS // (n * per_robot)))
        w = self.window
        self._records = self._record_arrays(w, n, w * n * per_robot, w * n * (n_t + 4))

    # -- a segment: begin, run, (write), finish ---------------------------------------------------
    def begin(self, first: int, stop: int) -> int:
        """Begin tick ``first`` for the teachers (a plan is published); the segment's last + 1.

        That is ``stop``, or the first tick at which a teacher may plan.
        """
        school = self.swarm.school
        for t, teacher in enumerate(self.teachers):
            if teacher.begin_tick():
                school.publish(t)
        quiet = min(teacher.quiet_ticks() for teacher in self.teachers)
        self._load_terms()
        robots = self.swarm.robots
        _, _, per_robot = self.swarm.ticker.buffers(robots.world.graph)  # type: ignore[attr-defined]
        self._fit_records(per_robot)
        return min(stop, first + 1 + quiet)

    def run(self, tick: int, end: int) -> None:
        """Play ticks ``tick .. end - 1``.

        Recorded, their rows are added to the records, which hold at most :attr:`window` ticks
        until :meth:`written`.
        """
        while tick < end:
            tick, why = self._call(tick, end)
            if why == GROW_SAMPLES:
                samples = self.swarm.robots.samples
                samples.grow(2 * samples.capacity)
            elif why == GROW_LOG:
                self._make_log_room()
            else:
                assert why == DONE, why

    def _make_log_room(self) -> None:
        """Room in the hand-in log for the visitors of the next tick.

        Unrecorded, the teachers first learn what the log holds (it is then empty); the log
        doubles until it reaches :data:`LOG_ROWS`, and beyond that only grows to what one tick
        hands in. Recorded, the rows of the ticks not written yet stay, and the log doubles.
        """
        robots = self.swarm.robots
        at_home = robots.arrays.node == robots.world.graph.home
        handed = int(robots.samples.count[at_home].sum())
        size = self._log[0].size
        if not self.recording:
            self._learn()
            if size >= LOG_ROWS and handed <= size:
                return
        fill = int(self._log_fill[0])
        room = max(2 * size, 2 * (fill + handed))
        self._log = tuple(_regrown(column, fill, room) for column in self._log)

    def finish(self, first: int, end: int) -> None:
        """After ticks ``first .. end - 1``: the teachers learn and count them; the tick is set."""
        for teacher in self.teachers:
            teacher.skip_ticks(end - first - 1)
        self._settle(end - 1)

    def written(self) -> None:
        """The records were written: empty them (and the hand-in log, all of it learned)."""
        self._learn()
        self._records[1][0] = 0
        self._log_fill[0] = 0
        self._learned = 0

    def _load_terms(self) -> None:
        """The teachers' advert inputs and earnings into :attr:`_terms`."""
        reward, damage, hops, epsilon, promise, count, mean_damage, mean_ticks = self._terms[:8]
        for t, teacher in enumerate(self.teachers):
            plan, eps, factor = teacher.advert_inputs()
            advertiser = teacher.advertiser
            earnings = advertiser.earnings
            reward[t], damage[t] = plan.expected_reward, plan.expected_damage
            hops[t], epsilon[t], promise[t] = advertiser.hops(plan), eps, factor
            count[t], mean_damage[t], mean_ticks[t] = (
                earnings.count, earnings.damage, earnings.ticks,
            )  # fmt: skip

    def _call(self, tick: int, end: int) -> tuple[int, int]:
        swarm = self.swarm
        robots, school = swarm.robots, swarm.school
        state, offers, book = school.state, school.offers, school.book
        a, world, s = robots.arrays, robots.world, robots.samples
        graph = world.graph
        events, scratch, per_robot = swarm.ticker.buffers(graph)  # type: ignore[attr-defined]
        if self._blocks.cand.shape[1] != scratch.cand.size:
            self._blocks = blocks_for(robots.n_robots, scratch.cand.size)
        observed = state.observed
        obs = state.obs
        for j, (r, t, damage, ticks) in enumerate(observed):
            obs[0][j], obs[1][j], obs[2][j], obs[3][j] = r, t, damage, ticks
        self._n_obs[0] = len(observed)
        observed.clear()
        lo, hi = TRUST_RANGE
        next_tick, why = run_ticks(
            (tick, end, per_robot, self.parallel),
            (robots.random._rng, robots.random.u, school._rng),
            (
                (a.node, a.target, a.carrying, a.teacher, a.plan, a.activity, a.reward,
                 a.delivered, a.damage, a.recent),
                (int(graph.home), world.site_mask, world.targets, graph.indptr, graph.indices,
                 graph.cost),
                (book.tables, np.zeros((0, 0, 0)), state.live_epsilon),
                (float(robots.locate_p), float(robots.pickup_reward),
                 float(robots.dropoff_reward), float(robots.retarget_p),
                 float(robots.failure_penalty), bool(robots.explore),
                 bool(robots.random_fallback), bool(robots.loop_guard)),
                (s.count, s.tick, s.src, s.dst, s.cost, s.failed, s.teacher),
                tuple(events),
                tuple(scratch),
                tuple(self._blocks),
            ),
            (
                state.u, state.trust, state.used, state.promised, state.baseline,
                state.last_delivery, state.source, state.current, state.offered, state.accepted,
                book.promises, state.where, state.owned, self._reports, *obs, self._n_obs,
                offers.robot, offers.teacher, offers.groups, offers.accepted, offers.entries,
                self._visitors, float(lo), float(hi), float(BASELINE_RATE),
                bool(school.crossover), bool(school.report_all), float(MIN_RATE),
            ),
            self._terms,
            (self._log_fill, *self._log),
            (swarm.ep_reward, swarm.ep_deliveries, swarm.ep_failures, swarm.tally_scratch,
             self._deciding),
            self._records,
        )  # fmt: skip
        n = int(self._n_obs[0])
        observed.extend(zip(*(column[:n].tolist() for column in obs), strict=True))
        return int(next_tick), int(why)

    def write(self, rec: RunRecorder, tick: int, k: int, episode: int) -> None:
        """Write tick ``tick`` (row ``k`` of the records) as :meth:`RunRecorder.tick` would."""
        step = self._load_tick(k)
        node, target, carrying, activity = (self._records[i][k] for i in (2, 3, 4, 5))
        x, y, heading = self.swarm.world.positions_at(node)  # type: ignore[attr-defined]
        rec.tick_of(self.swarm, step, tick, episode,
                    (node, target, carrying, activity, x, y, heading))  # fmt: skip

    def dense(self, rec: RunRecorder, first: int, n: int, episode: int) -> list[list[Entry]]:
        """The state, poses and reward events of ticks ``first .. first + n - 1``, encoded."""
        (_, _, node, target, carrying, activity, reward, deciding, ev_start, ev_robot, ev_kind,
         ev_value) = self._records[:12]  # fmt: skip
        swarm = self.swarm
        x, y, _ = swarm.world.positions_at(node[:n])  # type: ignore[attr-defined]
        return rec.rec.tick_batch(
            np.arange(first, first + n, dtype=np.int64), episode=episode, swarm=swarm.index,
            node=node[:n], target=rec.target_nodes(target[:n]), carrying=carrying[:n],
            teacher=swarm.global_teacher[deciding[:n]], reward=reward[:n],
            activity=activity[:n], x=x, y=y,
            events=(ev_start[: n + 1], ev_robot, ev_kind, ev_value),
            poses_every=rec.config.scenario.poses_every,
            state_every=rec.config.scenario.state_every,
        )  # fmt: skip

    def messages(self, rec: RunRecorder, first: int, n: int, episode: int) -> list[Entry | None]:
        """The ``/messages`` of ticks ``first .. first + n - 1`` (per tick or ``None``), encoded."""
        swarm = self.swarm
        (msg_start, kind, robot, teacher, entries, samples, accepted, expected, epsilon,
         groups) = self._records[12:22]  # fmt: skip
        strings = self._strings(rec)
        robots, teachers = swarm.robots.n_robots, len(self.teachers)
        m = int(msg_start[n])
        kind, robot, teacher = kind[:m].astype(np.int64), robot[:m], teacher[:m]
        plan = kind == _PLAN
        to_teacher = robots + teacher
        zeros = np.zeros(m, np.int64)
        return rec.rec.messages_batch(
            np.arange(first, first + n, dtype=np.int64), episode=episode, swarm=swarm.index,
            start=msg_start[: n + 1],
            columns=(
                kind, np.where(plan, to_teacher, robot), np.where(plan, robot, to_teacher),
                entries[:m], zeros, zeros, expected[:m], epsilon[:m], samples[:m],
                accepted[:m].astype(np.int64), robots + teachers + groups[:m],
            ),
            strings=strings,
        )  # fmt: skip

    def samples(self, rec: RunRecorder, first: int, n: int, episode: int) -> list[list[Entry]]:
        """The ``/samples`` of ticks ``first .. first + n - 1`` (per tick), encoded."""
        swarm = self.swarm
        log_start = self._records[22]
        tick, src, dst, cost, failed, robot, owner = self._log
        names = rec.parts.teacher_names
        everyone = swarm.school.report_all
        batches: list[tuple[int, str, np.ndarray]] = []
        at = [0]
        for k in range(n):
            a, b = int(log_start[k]), int(log_start[k + 1])
            if b > a:
                rows = np.arange(a, b)
                mine = owner[a:b]
                for t in range(len(self.teachers)):
                    name = names[swarm.global_teacher[t]]
                    if everyone:
                        batches.append((k, name, rows))
                    else:
                        chosen = rows[mine == t]
                        if chosen.size:
                            batches.append((k, name, chosen))
            at.append(len(batches))
        encoded = rec.rec.samples_batch(
            np.arange(first, first + n, dtype=np.int64), episode=episode, swarm=swarm.index,
            batches=batches, columns=(robot, tick, src, dst, cost, failed),
        )  # fmt: skip
        return [encoded[at[k] : at[k + 1]] for k in range(n)]

    def _strings(self, rec: RunRecorder) -> tuple[str, ...]:
        """The message strings: robot addresses, then the teachers', then the node ids by mask."""
        if self._message_strings is None:
            swarm = self.swarm
            names = rec.parts.teacher_names
            self._message_strings = (
                *(f"robot/{r}" for r in range(swarm.robots.n_robots)),
                *(f"teacher/{names[g]}" for g in swarm.global_teacher[:-1].tolist()),
                *swarm.school.offers.asked_nodes,
            )
        return self._message_strings

    def _load_tick(self, k: int) -> Step:
        """Row ``k`` of the records as the tick loop has it: its step; its messages and hand-ins.

        The messages and hand-ins are set in the school (``messages``, ``handed``).
        """
        swarm = self.swarm
        school = swarm.school
        (_, _, _, _, _, _, reward, deciding, ev_start, ev_robot, ev_kind, ev_value, msg_start,
         kind, robot, teacher, entries, samples, accepted, expected, epsilon, groups,
         log_start) = self._records  # fmt: skip
        a, b = ev_start[k], ev_start[k + 1]
        local = deciding[k]
        step = Step(reward[k], local, swarm.global_teacher[local], ev_robot[a:b], ev_kind[a:b],
                    ev_value[a:b])  # fmt: skip
        log = school.messages
        log.clear()
        a, b = msg_start[k], msg_start[k + 1]
        if b > a:
            n = int(b - a)
            asked = school.offers.asked_nodes
            mask = groups[a:b].tolist()
            log.extend_columns(
                kind=kind[a:b].tolist(), robot=robot[a:b].tolist(), teacher=teacher[a:b].tolist(),
                entries=entries[a:b].tolist(), corrupted=[0] * n, dropped=[0] * n,
                expected_reward=expected[a:b].tolist(), epsilon=epsilon[a:b].tolist(),
                samples=samples[a:b].tolist(), accepted=accepted[a:b].tolist(),
                node=[asked[m] if m else "" for m in mask],
            )  # fmt: skip
        school.handed.clear()
        a, b = log_start[k], log_start[k + 1]
        if b > a:
            rows = self._samples(int(a), int(b))
            owner = self._log[6][a:b]
            for t in range(len(self.teachers)):
                if school.report_all:
                    school.handed.append((t, rows))
                else:
                    mine = owner == t
                    if mine.any():
                        school.handed.append((t, rows if mine.all() else rows.select(mine)))
        return step

    def _samples(self, a: int, b: int) -> Samples:
        """Rows ``a .. b - 1`` of the hand-in log as a sample batch (copies)."""
        tick, src, dst, cost, failed, robot, _ = (column[a:b] for column in self._log)
        return Samples(src.copy(), dst.copy(), cost.copy(), failed.copy(), robot.copy(),
                       tick.copy())  # fmt: skip

    def _learn(self) -> None:
        """The teachers learn the samples handed in since the last time, in the order they came."""
        first, n = self._learned, int(self._log_fill[0])
        if n > first:
            everything, owner = self._samples(first, n), self._log[6][first:n]
            for t, teacher in enumerate(self.teachers):
                if self.swarm.school.report_all:
                    teacher.learn(everything)
                else:
                    mine = owner == t
                    if mine.any():
                        teacher.learn(everything if mine.all() else everything.select(mine))
        if self.recording:  # (the records of the ticks not written yet point into the log)
            self._learned = n
        else:
            self._log_fill[0] = 0

    def _settle(self, last: int) -> None:
        """After a segment: the teachers' samples and earnings, the swarm's tick as Python's."""
        self._learn()
        count, mean_damage, mean_ticks = self._terms[5:8]
        for t, teacher in enumerate(self.teachers):
            earnings = teacher.advertiser.earnings
            earnings.count = int(count[t])
            earnings.damage, earnings.ticks = float(mean_damage[t]), float(mean_ticks[t])
        swarm = self.swarm
        swarm.robots.tick = last
        swarm.robots.events.clear()
        school = swarm.school
        school.tick = last
        school.messages.clear()
        school.handed.clear()
