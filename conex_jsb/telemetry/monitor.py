"""Ground-station monitor: receive the conex MAVLink stream with pymavlink's mavutil, show a live table
(load attitude, hook forces, cable tensions, controllers, link quality), raise alarms, and record what
arrived to MCAP: each MAVLink message on ``/mavlink/<NAME>``, the conex messages also reassembled into the
simulation's samples (``/conex/*``), the link statistics once a second on ``/monitor/link``.

The receive path is :class:`LinkReceiver` (pure, property-tested); this module adds the state the table
shows and the alarms."""
from __future__ import annotations

import collections
import math
import select
import socket
import time
from dataclasses import asdict
from pathlib import Path
from typing import Callable

from .mavlink.receiver import LinkReceiver, dialect as _dialect
from .mavlink.streamer import CONEX_MESSAGES
from .settings import MonitorSettings, load_settings

class GroundMonitor:
    """State, alarms and recording of the monitor. ``handle_datagram`` is the whole receive path; ``run``
    adds a mavutil socket and the live table."""

    def __init__(self, settings: MonitorSettings | None = None, mcap_path: str | Path | None = None,
                 signing_key: bytes | None = None, clock: Callable[[], float] = time.monotonic,
                 slack_threshold_lb: float | None = None):
        """``slack_threshold_lb`` None: the presets' ``telemetry.mavlink.slack_threshold_lb`` (the stream's own)."""
        self.settings = settings or load_settings().monitor
        self.slack_threshold_lb = (load_settings().mavlink.slack_threshold_lb if slack_threshold_lb is None
                                   else slack_threshold_lb)
        self.clock = clock
        self.receiver = LinkReceiver(signing_key=signing_key, clock=clock)
        self.fields = {n: [f for f in getattr(_dialect(), f"MAVLink_{n.lower()}_message").fieldnames[1:]
                           if f != "slack_mask"] for n in CONEX_MESSAGES}      # the sample columns they carry
        self.values: dict[str, float] = {}
        self.statustext: collections.deque = collections.deque(maxlen=8)
        self._hist: collections.deque = collections.deque()   # (t_s, phi_deg, psi_deg)
        self._pending: dict[int, dict[str, float]] = {}       # time_boot_ms -> the sample being reassembled
        self._sink = None
        self._last_link_log = -math.inf
        if mcap_path is not None:
            from .mcap.writer import McapSink

            self._sink = McapSink(mcap_path, slack_threshold_lb=self.slack_threshold_lb,
                                  profile="conex-monitor")
            self._sink.open({"monitor": asdict(self.settings)})

    def handle_datagram(self, data: bytes) -> list:
        msgs = self.receiver.feed(data)
        for m in msgs:
            self._handle(m, time.time_ns())
        self._log_link()
        return msgs

    def _handle(self, m, now_ns: int) -> None:
        name = m.get_type()
        if name == "STATUSTEXT":
            self.statustext.append(m.text)
        elif name == "NAMED_VALUE_FLOAT":
            self.values.setdefault(m.name, m.value)
        fields = self.fields.get(name)
        if fields:
            t_s = m.time_boot_ms / 1000.0
            self.values.update({f: float(getattr(m, f)) for f in fields}, t_s=t_s)
            if name == "CONEX_LOAD_STATE":
                if self._hist and t_s < self._hist[-1][0] - 1.0:     # time went back: a new run
                    self._hist.clear()
                self._hist.append((t_s, m.phi_deg, m.psi_deg))
                while self._hist[0][0] < t_s - self.settings.lco_window_s:
                    self._hist.popleft()
            if self._sink is not None:
                self._pending.setdefault(m.time_boot_ms, {"t_s": t_s}).update(
                    {f: float(getattr(m, f)) for f in fields})
                self._flush_pending(keep_latest=True)
        if self._sink is not None:
            topic = f"/mavlink/{name}"
            self._sink.register_topic(topic, f"mavlink.{name}", {
                "title": f"mavlink.{name}", "type": "object", "properties": {k: {} for k in m.get_fieldnames()},
                "description": f"MAVLink {name} as received by the conex-jsb monitor"})
            ms = getattr(m, "time_boot_ms", None)
            self._sink.add(topic, now_ns, m.to_dict(), now_ns if ms is None else int(ms) * 1_000_000)

    def _flush_pending(self, keep_latest: bool) -> None:
        """The reassembled samples, but the newest (its other messages may be on their way), to the log."""
        for ms in sorted(self._pending)[:-1 if keep_latest else None]:
            self._sink.write(self._pending.pop(ms))

    def _log_link(self) -> None:
        now = self.clock()
        if self._sink is None or now - self._last_link_log < 1.0:
            return
        self._last_link_log = now
        st = self.receiver.stats
        self._sink.add("/monitor/link", time.time_ns(), {"wall_s": now, **asdict(st), "loss_fraction": st.loss_fraction,
                                                         "rates_hz": self.receiver.rates_hz()})

    def close(self) -> None:
        self.receiver.flush()
        if self._sink is not None:
            self._flush_pending(keep_latest=False)
            self._log_link()
            self._sink.close()
            self._sink = None

    def lco_amplitude_deg(self) -> float:
        """Half peak-to-peak of load roll and yaw over the window (the larger)."""
        if len(self._hist) < 2:
            return 0.0
        return max((max(h[i] for h in self._hist) - min(h[i] for h in self._hist)) / 2 for i in (1, 2))

    def alarms(self) -> list[str]:
        s, v, out = self.settings, self.values, []
        last = self.receiver.stats.last_rx_wall_s
        if last is None or self.clock() - last > s.stale_link_s:
            out.append("STALE LINK" + ("" if last is None else f": nothing for {self.clock() - last:.1f} s"))
        out += [f"REAR CABLE SLACK: {c[:2]} = {v[c]:.0f} lb" for c in ("T1_lb", "T2_lb")
                if c in v and v[c] <= self.slack_threshold_lb]
        out += [f"HOOK FORCE: {h} = {v[h]:.2f} g > {s.hook_force_limit_g:g} g" for h in ("tau_fwd_g", "tau_rear_g")
                if h in v and v[h] > s.hook_force_limit_g]
        amp = self.lco_amplitude_deg()
        if amp > s.lco_amplitude_limit_deg:
            out.append(f"LCO: amplitude {amp:.1f} deg > {s.lco_amplitude_limit_deg:g} deg")
        return out

    def table(self):
        from rich.table import Table

        v, st = self.values, self.receiver.stats
        t = Table("group", "values", title=f"conex-jsb monitor  t = {v.get('t_s', math.nan):.2f} s")
        for name, keys in self.fields.items():          # one row per conex message
            t.add_row(name[6:].lower().replace("_", " "), "  ".join(f"{k} {v[k]:8.2f}" for k in keys if k in v))
        t.add_row("link", st.summary())
        t.add_row("rates Hz", "  ".join(f"{k} {r:.1f}" for k, r in sorted(self.receiver.rates_hz().items())))
        t.add_row("alarms", "; ".join(self.alarms()) or "none")
        if self.statustext:
            t.add_row("events", " | ".join(self.statustext))
        return t

    def run(self, listen: str | None = None, duration_s: float | None = None, show: bool = True,
            stop: Callable[[], bool] | None = None) -> None:
        """Listen on ``listen`` (a mavutil URL of the network kinds) until ``duration_s`` passes, ``stop()``
        is true, or Ctrl-C."""
        from pymavlink import mavutil

        conn = mavutil.mavlink_connection(listen or self.settings.listen, source_system=255, source_component=190)
        conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)   # rides out a busy moment
        t_end = math.inf if duration_s is None else time.monotonic() + duration_s
        live = None
        if show:
            from rich.live import Live

            live = Live(self.table(), refresh_per_second=self.settings.refresh_hz)
            live.start()
        next_draw = 0.0
        try:
            while time.monotonic() < t_end and not (stop and stop()):
                select.select([conn.port], [], [], 0.05)
                while data := conn.recv():
                    self.handle_datagram(bytes(data))
                self._log_link()
                if live is not None and time.monotonic() >= next_draw:
                    live.update(self.table())
                    next_draw = time.monotonic() + 1.0 / self.settings.refresh_hz
        except KeyboardInterrupt:
            pass
        finally:
            if live is not None:
                live.stop()
            conn.close()
            self.close()
