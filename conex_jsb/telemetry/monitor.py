"""Ground-station monitor: receive the conex MAVLink stream with pymavlink's
mavutil, show a live table (load attitude, hook forces, cable tensions,
controllers, link quality), raise alarms, and record what arrived to MCAP.

The receive path is :class:`LinkReceiver` (pure, property-tested); this module
adds the state the table shows and the alarms."""
from __future__ import annotations

import collections
import math
import select
import socket
import time
from pathlib import Path
from typing import Any, Callable

from .mavlink.receiver import LinkReceiver
from .settings import MonitorSettings, load_settings

CONEX_FIELDS = {
    "CONEX_LOAD_STATE": ("phi_deg", "theta_deg", "psi_deg", "p_dps", "q_dps", "r_dps", "x_ft", "y_ft", "z_ft",
                         "u_fps", "v_fps", "w_fps", "airspeed_kt"),
    "CONEX_HOOK_FORCES": ("tau_fwd_g", "tau_rear_g", "theta_fwd_deg", "phi_fwd_deg", "theta_rear_deg",
                          "phi_rear_deg", "y_hook_fwd_ft", "y_cmd_ft"),
    "CONEX_CABLE_TENSIONS": ("T1_lb", "T2_lb", "T3_lb", "T4_lb"),
    "CONEX_CONTROLLERS": ("ach_cmd_ft", "clc_dL_ft", "ach_on", "clc_on"),
}


def _mavlink_schema(msg) -> dict:
    props = {}
    for name, ftype in zip(msg.get_fieldnames(), getattr(msg, "fieldtypes", [])):
        props[name] = {"type": "string"} if ftype == "char" else {}
    return {"title": f"mavlink.{msg.get_type()}", "type": "object", "properties": props,
            "description": f"MAVLink {msg.get_type()} as received by the conex-jsb monitor"}


def _jsonable_fields(msg) -> dict[str, Any]:
    out = {}
    for k in msg.get_fieldnames():
        v = getattr(msg, k)
        if isinstance(v, bytes):
            v = v.decode("utf-8", "replace")
        elif isinstance(v, float) and not math.isfinite(v):
            v = None
        elif isinstance(v, list):
            v = [None if isinstance(x, float) and not math.isfinite(x) else x for x in v]
        out[k] = v
    return out


class GroundMonitor:
    """State, alarms and recording of the monitor. ``handle_datagram`` is the
    whole receive path; ``run`` adds a mavutil socket and the live table."""

    def __init__(self, settings: MonitorSettings | None = None, mcap_path: str | Path | None = None,
                 signing_key: bytes | None = None, clock: Callable[[], float] = time.monotonic):
        self.settings = settings or load_settings().monitor
        self.clock = clock
        self.receiver = LinkReceiver(signing_key=signing_key, clock=clock)
        self.values: dict[str, float] = {}
        self.last_msg: dict[str, Any] = {}
        self.statustext: collections.deque = collections.deque(maxlen=8)
        self.heartbeats = 0
        self._hist: collections.deque = collections.deque()   # (t_s, phi_deg, psi_deg)
        self._pending: dict[int, dict[str, float]] = {}
        self._sink = None
        self._last_link_log = -math.inf
        if mcap_path is not None:
            from .mcap.writer import McapSink

            self._sink = McapSink(mcap_path, slack_threshold_lb=self.settings.slack_threshold_lb,
                                  profile="conex-monitor")
            self._sink.open({"monitor": {k: getattr(self.settings, k) for k in self.settings.__dataclass_fields__}})

    # -- receive path -------------------------------------------------------
    def handle_datagram(self, data: bytes) -> list:
        msgs = self.receiver.feed(data)
        now_ns = time.time_ns()
        for m in msgs:
            self._handle(m, now_ns)
        self._log_link()
        return msgs

    def _handle(self, m, now_ns: int) -> None:
        name = m.get_type()
        self.last_msg[name] = m
        if name == "HEARTBEAT":
            self.heartbeats += 1
        elif name == "STATUSTEXT":
            self.statustext.append(m.text if isinstance(m.text, str) else m.text.decode("utf-8", "replace"))
        elif name == "NAMED_VALUE_FLOAT":
            nm = m.name if isinstance(m.name, str) else m.name.decode("utf-8", "replace")
            self.values.setdefault(nm, m.value)
        fields = CONEX_FIELDS.get(name)
        if fields:
            for f in fields:
                self.values[f] = float(getattr(m, f))
            t_s = m.time_boot_ms / 1000.0
            self.values["t_s"] = t_s
            if name == "CONEX_LOAD_STATE":
                if self._hist and t_s < self._hist[-1][0] - 1.0:     # time went back: a new run
                    self._hist.clear()
                self._hist.append((t_s, m.phi_deg, m.psi_deg))
                while self._hist and self._hist[0][0] < t_s - self.settings.lco_window_s:
                    self._hist.popleft()
            if self._sink is not None:
                bucket = self._pending.setdefault(m.time_boot_ms, {"t_s": t_s})
                bucket.update({f: float(getattr(m, f)) for f in fields})
                self._flush_pending(keep_latest=True)
        if self._sink is not None:
            topic = f"/mavlink/{name}"
            self._sink.register_topic(topic, f"mavlink.{name}", _mavlink_schema(m))
            pub = int(getattr(m, "time_boot_ms", 0)) * 1_000_000 if hasattr(m, "time_boot_ms") else now_ns
            self._sink.add(topic, now_ns, _jsonable_fields(m), pub)

    def _flush_pending(self, keep_latest: bool) -> None:
        if not self._pending:
            return
        newest = max(self._pending)
        for ms in sorted(self._pending):
            if keep_latest and ms == newest:
                continue
            self._sink.write(self._pending.pop(ms))

    def _log_link(self) -> None:
        now = self.clock()
        if self._sink is None or now - self._last_link_log < 1.0:
            return
        self._last_link_log = now
        st = self.receiver.stats
        self._sink.add("/monitor/link", time.time_ns(), {
            "wall_s": now, "good": st.good, "bad": st.bad, "lost": st.lost, "loss_fraction": st.loss_fraction,
            "duplicates": st.duplicates, "out_of_order": st.out_of_order,
            "bad_reasons": dict(st.bad_reasons), "rates_hz": self.receiver.rates_hz()})

    def close(self) -> None:
        self.receiver.flush()
        if self._sink is not None:
            self._flush_pending(keep_latest=False)
            self._log_link()
            self._sink.close()
            self._sink = None

    # -- alarms ------------------------------------------------------------
    def lco_amplitude_deg(self) -> float:
        """Half peak-to-peak of load roll and yaw over the window (the larger)."""
        if len(self._hist) < 2:
            return 0.0
        phis = [h[1] for h in self._hist]
        psis = [h[2] for h in self._hist]
        return max((max(phis) - min(phis)) / 2, (max(psis) - min(psis)) / 2)

    def alarms(self) -> list[str]:
        s, v, out = self.settings, self.values, []
        last = self.receiver.stats.last_rx_wall_s
        if last is None or self.clock() - last > s.stale_link_s:
            out.append("STALE LINK" + ("" if last is None else f": nothing for {self.clock() - last:.1f} s"))
        for c in ("T1_lb", "T2_lb"):
            if c in v and v[c] <= s.slack_threshold_lb:
                out.append(f"REAR CABLE SLACK: {c[:2]} = {v[c]:.0f} lb")
        for h in ("tau_fwd_g", "tau_rear_g"):
            if h in v and v[h] > s.hook_force_limit_g:
                out.append(f"HOOK FORCE: {h} = {v[h]:.2f} g > {s.hook_force_limit_g:g} g")
        amp = self.lco_amplitude_deg()
        if amp > s.lco_amplitude_limit_deg:
            out.append(f"LCO: amplitude {amp:.1f} deg > {s.lco_amplitude_limit_deg:g} deg")
        return out

    # -- display -------------------------------------------------------------
    def table(self):
        from rich.table import Table

        v = self.values
        t = Table(title=f"conex-jsb monitor  t = {v.get('t_s', float('nan')):.2f} s", show_lines=False)
        t.add_column("group")
        t.add_column("values")
        fmt = lambda keys: "  ".join(f"{k} {v[k]:8.2f}" for k in keys if k in v)  # noqa: E731
        t.add_row("attitude", fmt(("phi_deg", "theta_deg", "psi_deg", "p_dps", "q_dps", "r_dps")))
        t.add_row("hooks", fmt(("tau_fwd_g", "tau_rear_g", "theta_fwd_deg", "phi_fwd_deg", "theta_rear_deg",
                                "phi_rear_deg", "y_hook_fwd_ft", "y_cmd_ft")))
        t.add_row("cables", fmt(("T1_lb", "T2_lb", "T3_lb", "T4_lb")))
        t.add_row("controllers", fmt(("ach_cmd_ft", "ach_on", "clc_dL_ft", "clc_on")))
        st = self.receiver.stats
        rates = self.receiver.rates_hz()
        t.add_row("link", f"good {st.good}  bad {st.bad}  lost {st.lost} ({100 * st.loss_fraction:.1f} %)  "
                          f"dup {st.duplicates}  late {st.out_of_order}")
        t.add_row("rates Hz", "  ".join(f"{k} {r:.1f}" for k, r in sorted(rates.items())))
        t.add_row("alarms", "; ".join(self.alarms()) or "none")
        if self.statustext:
            t.add_row("events", " | ".join(self.statustext))
        return t

    def run(self, listen: str | None = None, duration_s: float | None = None, show: bool = True,
            stop: Callable[[], bool] | None = None) -> None:
        """Listen on ``listen`` (a mavutil URL) until ``duration_s`` passes,
        ``stop()`` is true, or Ctrl-C."""
        from pymavlink import mavutil

        conn = mavutil.mavlink_connection(listen or self.settings.listen, source_system=255, source_component=190)
        sock = getattr(conn, "port", None)
        if isinstance(sock, socket.socket):
            try:   # a bigger receive buffer rides out a busy moment of this process
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
            except OSError:
                pass
        t_end = None if duration_s is None else time.monotonic() + duration_s
        live = None
        if show:
            from rich.live import Live

            live = Live(self.table(), refresh_per_second=self.settings.refresh_hz)
            live.start()
        next_draw = 0.0
        try:
            while (t_end is None or time.monotonic() < t_end) and not (stop and stop()):
                if sock is not None and hasattr(sock, "fileno"):
                    select.select([sock], [], [], 0.05)
                while True:
                    data = conn.recv()
                    if not data:
                        break
                    self.handle_datagram(bytes(data) if not isinstance(data, bytes) else data)
                if sock is None:
                    time.sleep(0.01)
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
