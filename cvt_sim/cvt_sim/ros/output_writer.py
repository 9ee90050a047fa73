"""What ``sim_node``'s stepping loop calls to publish: every output due at tick k, built by
:mod:`.messages` and written inline (the stepping thread), by a publisher thread, or handed to the output
process through its shared-memory ring (:mod:`.output_process`); a topic nobody subscribes to costs nothing.
"""
from __future__ import annotations

import time

from .messages import (B_CHAIN, B_CLOCK, B_JOINTS, B_RATIO, B_STATUS, create_output_publishers, output_batch,
                       OutputMessages, Publisher, PUBLISH_DRAIN_S, wanted_mask)
from .plant.settings import RATE_PARAMS, rate_divisor

RATE_BITS = {"rate_joint_states": B_JOINTS, "rate_ratio": B_RATIO, "rate_status": B_STATUS,
             "rate_chain": B_CHAIN}           # the outputs each rate parameter paces
SUBSCRIBERS_RECHECK_S = 0.02   # subscription counts (a middleware call each) are refreshed this often (wall)


class OutputWriter:
    """Every output due at the plant's tick, built and written per the ``publisher`` parameter."""

    def __init__(self, node, plant, p: dict, log, ros_args: list[str]):
        from ..simulate import ELEMENT_RECORD_COLUMNS, SCALAR_RECORD_FIELDS
        self.node, self.plant, self.p, self.log = node, plant, p, log
        self.ring = None
        self.ring_error: str | None = None
        self.pubs: dict[int, object] = {}            # output writers by topic bit (none while the ring writes)
        if p["publisher"] == "process":
            from .output_process import OutputRing
            self.ring = OutputRing(plant.sim.model.n, len(SCALAR_RECORD_FIELDS), len(ELEMENT_RECORD_COLUMNS),
                                   p["frame_id"], p["qos_depth"], node.get_name(), node.get_namespace(), ros_args)
        else:
            self.pubs = create_output_publishers(node, p["qos_depth"])
        self.msgs = OutputMessages(plant.sim, p["frame_id"])
        self.publisher = Publisher(p["publisher"] == "thread")
        # the node's own records (diagnostics) are written by a thread in every publisher mode: converting a
        # 45-key DiagnosticArray to its C message took the stepping thread 0.2-0.4 ms, most of a period's
        # slack, and each record made a late period (2-3 per 1 000 at 2 records a second, 0.6-1.0 at one in 5 s)
        self.aside = self.publisher if self.publisher.threaded else Publisher(True)
        self.pending: list = []             # messages of this period not yet handed to the publisher
        self._wanted: int | None = None       # bits of the writers with a subscriber (inline / thread)
        self._wanted_wall = 0.0
        self.rates_changed = True
        self.div: dict[str, int] = {}

    def divisors(self) -> dict[str, int]:
        return {r: rate_divisor(self.p[r], self.plant.period) for r in RATE_PARAMS}

    def _subscribed(self) -> int:
        if self.ring is not None:
            return self.ring.wanted
        now = time.monotonic()
        if self._wanted is None or now - self._wanted_wall > SUBSCRIBERS_RECHECK_S:
            self._wanted_wall = now
            self._wanted = wanted_mask(self.pubs)
        return self._wanted

    def publish(self, out) -> None:
        """Every output due at tick k, stamped with the simulated time of the state (``out``: the loop's outlet)."""
        if self.rates_changed:
            self.div = self.divisors()
            self.rates_changed = False
        k, sim = self.plant.k, self.plant.sim
        mask = B_CLOCK if self.p["publish_clock"] else 0
        for r, d in self.div.items():
            if d > 0 and k % d == 0:
                mask |= RATE_BITS[r]
        mask &= self._subscribed()           # a topic nobody subscribes to costs nothing
        if not mask:
            return
        if self.ring is not None:
            self._publish_ring(mask, out)
            return
        m = self.msgs
        if mask & ~B_CLOCK:
            if not m.refresh():
                self.plant.set_fault(f"non-finite state at t = {m.t:.6g} s", out)
                return
            if mask & B_CHAIN:
                m.refresh_elements()
        self.pending.extend(output_batch(m, self.pubs, mask, sim.state.t))

    def _publish_ring(self, mask: int, out) -> None:
        from . import output_process as O
        ring, sim = self.ring, self.plant.sim
        slot = ring.claim() if ring.alive() else None
        if slot is None:
            self._ring_failed()
            self.publish(out)
            return
        rec_end = O.SLOT_REC + ring.nrec
        if mask & ~B_CLOCK and not sim.fill_record(slot[O.SLOT_REC:rec_end]):
            self.plant.set_fault(f"non-finite state at t = {sim.state.t:.6g} s", out)
            return
        if mask & B_CHAIN:
            sim.fill_elements(slot[rec_end:].reshape(ring.n, ring.ncols))
        slot[O.SLOT_T] = sim.state.t
        slot[O.SLOT_MASK] = mask
        ring.commit()

    def _ring_failed(self) -> None:
        """The output process is gone: say so, and publish from this process from now on."""
        err = self.ring.error or "output process gone"
        self.log.error(f"{err}; publishing from the plant's own thread from now on")
        self.ring_error = err
        self.ring = None
        self.pubs = create_output_publishers(self.node, self.p["qos_depth"])
        self._wanted = None

    def publish_aside(self, pub, msg) -> None:
        """A message that is not one of the period's outputs, written off the stepping thread."""
        self.aside.put([(pub, msg)])

    def handoff(self) -> None:
        if self.pending:
            batch, self.pending = self.pending, []
            self.publisher.put(batch)

    def errors(self) -> list[str]:
        out = []
        if self.publisher.error:
            out.append(f"publisher thread: {self.publisher.error}")
        if self.aside is not self.publisher and self.aside.error:
            out.append(f"diagnostics writer: {self.aside.error}")
        if self.ring is not None and not self.ring.alive():
            out.append(self.ring.error)
        if self.ring_error:
            out.append(f"{self.ring_error}: publishing from the plant's thread")
        return out

    def close(self) -> None:
        self.handoff()
        self.publisher.close()          # the last periods' messages go out before the node goes
        if self.aside is not self.publisher:
            self.aside.close()
        if self.ring is not None:
            self.ring.close(PUBLISH_DRAIN_S)
