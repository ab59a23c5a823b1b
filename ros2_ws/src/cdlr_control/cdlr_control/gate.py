"""When the FSMVA controller runs, holds or starts, and which S_index each step uses: ROS-free.

The fsmva node is a thin shell: it converts the messages (S_index, e-stop,
driver brake, sensor samples) into calls on a ControlGate and applies what
comes out to the FsmvaController (freeze() / resume(t)), so the start and
freeze policy and the lockstep pairing are unit-tested without DDS.

Start (wall clock, the robot): the driver holds the drums until the first
command and the first S_index heartbeat have arrived, so the reference must
not run before: the controller starts frozen (holding torques, which release
the driver's hold) and starts the reference once the heartbeat flows and
neither the e-stop nor the brake is on, whatever order the nodes were
started in. Lockstep starts in step (no start wait).

Freeze: the e-stop or the driver's brake freezes the controller; when both
are off again it resumes (the reference continues from where it froze).
Each flag may come by two paths (DDS, and the in-process bus of a composed
process: cdlr_common.inprocess); a stop holds while any path says stop.

Lockstep (paired): a stop applies from a sample fixed by where its publisher
put it among the samples, not by how late it is served, so that every run
freezes at the same sample:

* the supervisor publishes an e-stop that latched at sample j between the
  S_index of j - 1 and that of j: it applies from sample j + 1 (the indices
  received when it is served, plus one);
* the driver publishes its brake between two encoder samples: it applies from
  the first sample published after it (the encoder samples received when it
  is served).

That needs the flag served in its publisher's order with the streams: the
in-process bus keeps the publish order, the EventsExecutor (the default,
cdlr_common.node.make_executor) serves in arrival order, which one publisher's
messages keep. (With CDLR_EXECUTOR=single an executor serves the ready
subscriptions in creation order: the node subscribes to the e-stop before
the S_index and to the brake after the streams, right unless messages of
two samples wait at once.) A flag served out of that order (lost on the
loopback and repaired by the reliable QoS) falls on a later sample, never an
earlier one.
A clear (the reset) applies when served. Otherwise (wall clock) a flag applies
when it arrives.

Lockstep pairing (lockstep and wait_for_index): sample k is computed only once
the S_index of sample k - 1 has arrived, and uses exactly that index, whatever
else has arrived: deterministic. Otherwise every sample is computed at once
with the newest index and its age.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

FREEZE = 'freeze'
RESUME = 'resume'


@dataclass(frozen=True)
class Transition:
    """What the controller must do now: action FREEZE or RESUME (resume at the gate's last_t)."""
    action: str
    message: str
    warning: bool = False      # a hold or resume while running (the start's messages are information)


class ControlGate:
    """The fsmva node's start, freeze and lockstep pairing decisions (see module docstring)."""

    def __init__(self, lockstep: bool = False, wait_for_index: bool = True, dt: float = 1e-3):
        self.lockstep = bool(lockstep)
        self.wait_for_index = bool(wait_for_index)
        self.dt = float(dt)
        self.index: float | None = None     # the newest S_index (0 for an unreadable one)
        self.index_count = 0                # S_index samples received
        self.index_history: dict[int, float] = {}   # lockstep: sequence number -> S_index
        self.index_rx_t: float | None = None        # sensor time of the last sample when the index arrived
        self._estop_paths: dict[str, int | None] = {}     # path -> from which sample it holds (None: clear)
        self._brake_paths: dict[str, int | None] = {}
        self.encoders_received = 0          # lockstep: encoder samples received (the brake's reference)
        self.awaiting_start = not self.lockstep
        self.last_t = 0.0                   # sensor time of the last computed sample
        self.processed = 0                  # samples computed
        self.pending: deque = deque()       # samples waiting for their S_index (lockstep)

    @property
    def estop(self) -> bool:
        """Some path says e-stop (as served; in lockstep it may apply from a later sample)."""
        return any(v is not None for v in self._estop_paths.values())

    @property
    def brake(self) -> bool:
        """Some path says the driver brakes."""
        return any(v is not None for v in self._brake_paths.values())

    @property
    def paired(self) -> bool:
        """Lockstep with the supervisor: each sample waits for the previous sample's S_index."""
        return self.lockstep and self.wait_for_index

    # ---- inputs ------------------------------------------------------------
    def index_arrived(self, value: float) -> bool:
        """One S_index value; False if it was unreadable (then it counts as 0, the most conservative)."""
        readable = math.isfinite(value) and 0.0 <= value <= 1.0
        self.index = value if readable else 0.0
        if self.lockstep:
            self.index_history[self.index_count] = self.index
        self.index_count += 1
        self.index_rx_t = self.last_t
        return readable

    def encoder_arrived(self) -> None:
        """An encoder sample was received (lockstep: where the driver's brake falls among the samples)."""
        self.encoders_received += 1

    def set_estop(self, on: bool, path: str = 'dds') -> None:
        """The supervisor's e-stop by one path ('dds', 'bus'); a repeat keeps the sample it applies from."""
        self._set(self._estop_paths, on, path, self.index_count + 1)

    def set_brake(self, on: bool, path: str = 'dds') -> None:
        """The driver's brake by one path; a repeat keeps the sample it applies from."""
        self._set(self._brake_paths, on, path, self.encoders_received)

    def _set(self, paths: dict, on: bool, path: str, paired_start: int) -> None:
        """One path's flag: a new stop applies from paired_start (lockstep) or at once; a repeat, or the same
        stop by the other path, keeps the earliest sample already set."""
        if not on:
            paths[path] = None
        elif paths.get(path) is None:
            held = [v for v in paths.values() if v is not None]
            paths[path] = min([paired_start if self.paired else 0, *held])

    def _holds(self, paths: dict) -> bool:
        """Whether a flag holds the next sample to compute (sample number `processed`)."""
        return any(start is not None and self.processed >= start for start in paths.values())

    # ---- start and freeze ---------------------------------------------------
    def transition(self, frozen: bool) -> Transition | None:
        """What the controller (frozen or not) must do after an input; None: nothing."""
        if self.awaiting_start:
            if self.index_count == 0 or self.estop or self.brake:
                if not frozen:
                    return Transition(FREEZE, 'waiting for the S_index heartbeat before starting the reference')
                return None
            self.awaiting_start = False
            return Transition(RESUME, 'heartbeat received: reference started')
        estop, brake = self._holds(self._estop_paths), self._holds(self._brake_paths)
        hold = estop or brake
        if hold and not frozen:
            return Transition(FREEZE, 'frozen: ' + ('e-stop' if estop else 'driver brake'), warning=True)
        if not hold and frozen:
            return Transition(RESUME, 'resumed after reset', warning=True)
        return None

    # ---- the samples and their S_index ---------------------------------------
    def push(self, sample: Any) -> None:
        """A synchronised sensor sample to compute (in arrival order)."""
        self.pending.append(sample)

    def next_sample(self) -> Any | None:
        """The next sample that may be computed now, or None (none pending, or its S_index not yet in)."""
        if self.pending and (not self.paired or self.index_count >= self.processed):
            return self.pending.popleft()
        return None

    def index_for_step(self, t: float) -> tuple[float | None, float | None]:
        """(S_index, its age) for the step of the sample at sensor time t; call once per computed sample."""
        self.last_t = t
        if self.paired:
            # exactly the index of the previous sample, whatever else has arrived: deterministic
            k = self.processed - 1
            index = self.index_history.pop(k, None) if k >= 0 else None
            self.index_history.pop(k - 1, None)
            return index, (self.dt if index is not None else None)
        age = None if self.index_rx_t is None else max(0.0, t - self.index_rx_t)
        return self.index, age

    def step_done(self) -> None:
        """The sample of the last index_for_step() has been computed."""
        self.processed += 1
