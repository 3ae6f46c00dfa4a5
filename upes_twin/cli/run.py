"""`upes-twin run`: one scenario, its metrics table, and Rerun's ways to record or stream it."""

from __future__ import annotations

import argparse
import os
import socket
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any
from urllib.parse import quote, urlsplit

from upes_twin.cli.common import check_writable, json_out
from upes_twin.errors import ConfigError, format_validation_error

if TYPE_CHECKING:
    from upes_twin.sim.scenario import Scenario


#: The longest run [s, simulated] whose kernels run as Python (:func:`.jit.interpret`): up to
#: about 20 s its samples cost less in Python than numba's start-up (docs/performance.md).
INTERPRETED_UP_TO_S = 5.0


def cmd_run(args: argparse.Namespace) -> int:
    from upes_twin.reproduction.report import metrics_table
    from upes_twin.sim import provenance
    from upes_twin.sim.scenario import load_scenario, scenario_params
    from upes_twin.sim.simulation import run

    file_scn, path = load_scenario(args.scenario)
    scn = _apply_flags(file_scn, args)
    if scn.duration_s <= INTERPRETED_UP_TO_S:
        from upes_twin.plant import jit

        jit.interpret()  # the same numbers, without numba's 0.8 s start (docs/performance.md)
    params = scenario_params(scn, path, args.params)
    device_log = getattr(args, "device_log", None)  # the scenario scripts' parser has none
    check_writable(args.json, args.save, device_log)
    if args.url and not (args.connect or args.serve or args.stdout):
        args.connect = True  # --url names the viewer to connect to
    if args.connect:
        _probe_viewer(args.url or DEFAULT_CONNECT_URL)
    if args.serve:
        _probe_free(GRPC_PORT, WEB_VIEWER_PORT)
    gains = {s.name: _gains(scn, s.name, args, params) for s in scn.joint}
    paper, not_comparable = provenance.paper_comparison(file_scn, scn, params, gains)
    print(_header(file_scn, scn, path, params, gains, args), flush=True)
    live = _live_stream(args, [j.name for j in scn.joint])
    kwargs = {
        "params": params,
        "progress": _progress_printer(scn.duration_s) if args.progress else None,
    }
    if live:
        kwargs.update(on_chunk=live.send, chunk_s=LIVE_CHUNK_S)
    if args.save:
        from upes_twin.viewer import run_recorded

        # Recorded as it runs; the file replaces --save only once complete.
        res = run_recorded(scn, path, Path(args.save), **kwargs)
    else:  # the controllers' signals go only into a recording or a live stream
        res = run(scn, path, record_signals=bool(live), **kwargs)
    print(metrics_table(res.metrics, paper, res.controllers, not_comparable))
    print(safety_lines(res.safety))
    if args.save:
        print(f"wrote {args.save}")
    if device_log:
        from upes_twin.sim.devicelog import write_log

        print("wrote {} and {}".format(*write_log(device_log, res)))
    json_out(
        args.json,
        {
            "scenario": scn.model_copy(update={"params": None}).model_dump(mode="json"),
            "scenario_file": str(path),
            "params_file": args.params,
            "params": params.model_dump(mode="json"),
            "seed": scn.seed,
            "duration_s": scn.duration_s,
            "controllers": res.controllers,
            "gains": res.gains,
            "metrics": res.metrics,
            "safety": res.safety,
            "paper": {
                "table": file_scn.paper.get("table"),
                "comparable": paper is not None,
                "reason": not_comparable,
                "values": paper,
            }
            if paper or not_comparable
            else None,
            "software": provenance.software(),
            "git": provenance.git_state(),
        },
    )
    if live:  # last: --serve keeps serving here until Ctrl-C
        live.finish(res, args)
    return 0


def safety_lines(safety: dict[str, Any]) -> str:
    """The supervisor's trips, one line each with the time to the safe state, or that none."""
    if not safety.get("enabled"):
        return "safety: supervisor off ([safety] enabled = false)"
    if not safety["trips"]:
        return "safety: no trip"
    lines = ["safety trips:"]
    for trip in safety["trips"]:
        safe = safety["time_to_safe_s"].get(trip["joint"])
        after = "not reached" if safe is None else f"{safe:.3f} s after the trip"
        when, joint, reason = trip["time_s"], trip["joint"], trip["reason"]
        lines.append(f"  {when:8.3f} s  {joint:<14} {reason:<24} safe state {after}")
    return "\n".join(lines)


#: The flag that sets each Scenario field from the command line.
_FLAGS = {"duration_s": "--duration", "seed": "--seed", "controller": "--controller"}


def _apply_flags(scn: Scenario, args: argparse.Namespace) -> Scenario:
    """The scenario with --duration, --seed and --controller applied, validated as a file is."""
    from pydantic import ValidationError

    from upes_twin.sim.scenario import Scenario

    update: dict[str, Any] = {}
    if args.duration is not None:
        update["duration_s"] = args.duration
    if args.seed is not None:
        update["seed"] = args.seed
    if args.controller:
        from upes_twin.control.controller import controller_class

        try:
            controller_class(args.controller)
        except ConfigError as err:
            raise ConfigError(f"--controller: {err}") from None
        update["controller"] = args.controller
        update["joint"] = [{**j.model_dump(), "controller": args.controller} for j in scn.joint]
    if not update:
        return scn
    try:
        return Scenario.model_validate({**scn.model_dump(), **update})
    except ValidationError as err:
        first = err.errors()[0]
        field = str(first["loc"][0]) if first["loc"] else ""
        if field not in _FLAGS:  # a check of the whole scenario: a fault after the end, say
            given = ", ".join(sorted({_FLAGS[k] for k in update if k in _FLAGS}))
            raise ConfigError(f"{given}: {format_validation_error(err)}") from None
        raise ConfigError(
            f"{_FLAGS[field]}: {first['msg']} (got {first.get('input')!r}); "
            f"allowed: {_allowed(field)}"
        ) from None


def _allowed(field: str) -> str:
    """The range of a Scenario field in words, from its pydantic constraints."""
    from upes_twin.sim.scenario import Scenario

    info = Scenario.model_fields[field]
    kind = "an integer" if info.annotation is int else "a finite number"
    words = {"gt": ">", "ge": ">=", "lt": "<", "le": "<="}
    bounds = [
        f"{op} {getattr(m, name)}"
        for m in info.metadata
        for name, op in words.items()
        if getattr(m, name, None) is not None
    ]
    return f"{kind} {' and '.join(bounds)}".strip() + (
        f" ({info.description})" if info.description else ""
    )


def _gains(scn: Scenario, joint: str, args: argparse.Namespace, params: Any) -> dict[str, Any]:
    """Gains of a driven joint as the run will use them (validated now, not mid-run)."""
    from upes_twin.control.controller import controller_params
    from upes_twin.joints import joint_kind
    from upes_twin.sim.scenario import joint_gains

    spec = next(s for s in scn.joint if s.name == joint)
    name = scn.controller_of(spec)
    where = f"{args.scenario}: joint {joint} gains"
    overrides = joint_gains(params, name, spec)
    return controller_params(name, joint_kind(joint), overrides, where).model_dump()


def _header(
    file_scn: Scenario,
    scn: Scenario,
    path: Path,
    params: Any,
    gains: dict[str, dict[str, Any]],
    args: argparse.Namespace,
) -> str:
    """What is run: scenario, controller and gains per joint, seed, duration, wearer, load and
    parameter file, and a note when the scenario defines a sweep."""
    from upes_twin.plant.load import LOADS
    from upes_twin.sim.provenance import params_diff, published_gains
    from upes_twin.sim.scenario import scenario_params
    from upes_twin.wearer.anthropometry import SUBJECTS

    replaced = sorted({file_scn.controller_of(s) for s in file_scn.joint} - {args.controller})
    if args.controller and replaced:
        lines = [f"{scn.name} with --controller {args.controller} instead of {', '.join(replaced)}"]
    else:
        lines = [f"{scn.name}: {scn.description}"]
    for spec in scn.joint:
        name = scn.controller_of(spec)
        published = published_gains(name, spec.name)
        own = [k for k, v in gains[spec.name].items() if published.get(k) != v]
        # an unset optional gain (IPSMC-LESO's omega_o: Table 3's betas instead) is left out
        text = ", ".join(f"{k}={_num(v)}" for k, v in gains[spec.name].items() if v is not None)
        note = f"overridden: {', '.join(own)}" if own else "published defaults"
        lines.append(f"  {spec.name}: {name}, gains {text} ({note})")
    wearer = next((k for k, v in SUBJECTS.items() if v == params.wearer), "custom")
    load = next((k for k, v in LOADS.items() if v == params.load), "custom")
    lines.append(
        f"  seed {scn.seed}, duration {scn.duration_s:g} s; wearer {wearer} "
        f"({params.wearer.height_m:g} m, {params.wearer.mass_kg:g} kg); load {load} "
        f"({params.load.mass_kg:g} kg)"
    )
    if args.params:
        diff = params_diff(scenario_params(scn, path), params)
        lines.append(
            f"  params file {args.params}: "
            + (f"changes {', '.join(diff)}" if diff else "changes nothing over the scenario")
        )
    if scn.sweep:
        from upes_twin.sim.scenario import sweep_size

        runs = sweep_size(scn)
        lines.append(
            f"  note: this runs the base case of a {runs}-run sweep "
            f"({', '.join(scn.sweep)}); `upes-twin batch {args.scenario}` runs them all"
        )
    return "\n".join(lines)


def _num(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


#: Where --connect looks for a viewer without --url: rerun's default gRPC URL (rerun-sdk 0.41,
#: ``RecordingStream.connect_grpc``: "The default is `rerun+http://127.0.0.1:9876/proxy`").
DEFAULT_CONNECT_URL = "rerun+http://127.0.0.1:9876/proxy"
#: Seconds to wait for the viewer's TCP port to answer before giving up.
CONNECT_TIMEOUT_S = 2.0


def _probe_viewer(url: str) -> None:
    """ConfigError unless something listens at the viewer URL (a plain TCP connect)."""
    parts = urlsplit(url.replace("rerun+", "", 1))
    try:
        host, port = parts.hostname, parts.port or (443 if parts.scheme == "https" else 9876)
    except ValueError:
        host = None
    if not host or parts.scheme not in ("http", "https", "rerun"):
        raise ConfigError(f"--url: {url!r} is not a Rerun URL (e.g. {DEFAULT_CONNECT_URL})")
    try:
        socket.create_connection((host, port), timeout=CONNECT_TIMEOUT_S).close()
    except OSError:
        raise ConfigError(
            f"no Rerun viewer at {url}; start one with `rerun` or use --save FILE.rrd"
        ) from None


#: Simulated seconds per chunk when streaming live (each chunk costs Rerun about 10 ms).
LIVE_CHUNK_S = 0.5


class _LiveStream:
    """Streams a run to a viewer (--connect, --serve, --stdout, or a spawned viewer) as it runs."""

    def __init__(self, args: argparse.Namespace, driven: list[str]) -> None:
        import rerun as rr

        from upes_twin import viewer as recording

        self._recording = recording
        bp = recording.blueprint(driven)
        if args.serve:
            rr.init("upes_twin", default_enabled=True, strict=True)
            self.rec = rr.get_global_data_recording()
            grpc = self.rec.serve_grpc(grpc_port=GRPC_PORT, default_blueprint=bp)
            rr.serve_web_viewer(
                web_port=WEB_VIEWER_PORT,
                open_browser=bool(os.environ.get("DISPLAY")),
                connect_to=grpc,
            )
            print(
                f"serving the run live: open http://localhost:{WEB_VIEWER_PORT}/?url="
                f"{quote(grpc, safe=':/')} in a browser, or run `rerun {grpc}` (Ctrl-C to stop)",
                flush=True,
            )
        else:
            self.rec = rr.script_setup(args, "upes_twin", default_blueprint=bp)
        self._scene = None
        self._started = False

    def send(self, result: Any, k0: int, k1: int) -> None:
        """Send samples k0..k1-1 (the first call also sends the static parts)."""
        if not self._started:
            self._scene = self._recording.log_static(result, self.rec)
            self._started = True
        self._recording.log_chunk(result, self.rec, k0, k1, scene=self._scene)

    def finish(self, result: Any, args: argparse.Namespace) -> None:
        """Send the info documents again, now with the metrics, and close the stream; --serve
        serves until Ctrl-C or SIGTERM, which end the command as an interruption (130 or 143;
        rerun's own teardown would take either for a clean exit)."""
        import rerun as rr

        self._recording.log_info(result, self.rec)
        if not args.serve:
            rr.script_teardown(args)
            return
        print("run finished; still serving it (Ctrl-C to stop)", flush=True)
        while True:
            time.sleep(1.0)


#: Ports of --serve's web viewer and of the gRPC server it reads from (rerun's defaults,
#: ``rr.serve_web_viewer`` and ``RecordingStream.serve_grpc``).
WEB_VIEWER_PORT = 9090
GRPC_PORT = 9876


def _probe_free(*ports: int) -> None:
    """ConfigError if a port --serve needs is taken (rerun would log errors and drop the data)."""
    for port in ports:
        with socket.socket() as sock:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                sock.bind(("0.0.0.0", port))
            except OSError:
                raise ConfigError(
                    f"--serve: port {port} is in use (another Rerun viewer or server?); stop it, "
                    "or use --connect to stream to a running viewer, or --save FILE.rrd"
                ) from None


def _live_stream(args: argparse.Namespace, driven: list[str]) -> _LiveStream | None:
    """A live stream if the Rerun flags ask for one; None for --save alone or --headless.

    No flag at all asks for a spawned viewer; without a display that is said in one line.
    """
    if args.connect or args.serve or args.stdout:
        return _LiveStream(args, driven)
    if args.save or args.headless:
        return None
    if not os.environ.get("DISPLAY"):
        sys.stderr.write(
            "no display: not spawning a Rerun viewer; record with --save FILE.rrd, watch in a "
            "browser with --serve, or silence this with --headless\n"
        )
        return None
    return _LiveStream(args, driven)


def _progress_printer(duration: float):
    def show(t: float) -> None:
        sys.stderr.write(f"\r  t = {t:5.1f} / {duration:.1f} s")
        if t + 1.0 > duration:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


def add_rerun_args(parser: argparse.ArgumentParser) -> None:
    """Rerun's script flags, as ``rr.script_add_args`` (rerun-sdk 0.41) adds them, without
    importing rerun (0.4 s) in every command; a test checks that the two sets match."""
    parser.add_argument("--headless", action="store_true", help="Don't show GUI")
    parser.add_argument(
        "--connect", dest="connect", action="store_true", help="Connect to an external viewer"
    )
    parser.add_argument(
        "--serve",
        dest="serve",
        action="store_true",
        help="Host a GRPC & web server and open a web viewer connecting to it.",
    )
    parser.add_argument("--url", type=str, default=None, help="Connect to this Rerun URL")
    parser.add_argument(
        "--save", type=str, default=None, help="Save data to a .rrd file at this path"
    )
    parser.add_argument(
        "--stdout",
        dest="stdout",
        action="store_true",
        help="Log data to standard output, to be piped into a Rerun Viewer",
    )


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register run, with Rerun's own flags (--save, --connect, --serve, --stdout, --headless)."""
    p = sub.add_parser(
        "run",
        help="run one scenario and print its metrics",
        description="Run one scenario and print what ran and its metrics. The plant parameters "
        "are layered, each layer changing only the fields it names: defaults, then the "
        "scenario (its params file, wearer, load, overrides), then --params FILE, then the "
        "flags. The paper's values are printed beside the twin's only for the paper's "
        "experiment as published (its controller and gains, full duration, unchanged plant). "
        "Without a Rerun flag a viewer is spawned; --headless runs without one.",
    )
    p.add_argument("scenario", help="bundled scenario name or path to a .toml file")
    p.add_argument("--controller", help="use this controller on every driven joint")
    p.add_argument("--seed", type=int, help="override the scenario's seed (an integer >= 0)")
    p.add_argument(
        "--params",
        help="parameter file (TOML) laid over the scenario's parameters: only the fields it "
        "names change",
    )
    p.add_argument("--duration", type=float, help="override the duration [s] (> 0 and <= 3600)")
    p.add_argument(
        "--json",
        help="write what redoes the run to this JSON file: resolved scenario and parameters, "
        "gains, seed, versions, git commit, metrics",
    )
    p.add_argument("--progress", action="store_true", help="print simulated time as it runs")
    p.add_argument(
        "--device-log",
        metavar="FILE.csv",
        help="also write the run as a device log (what the load cell and encoders measured) "
        "with its sidecar FILE.json (docs/device-logs.md)",
    )
    add_rerun_args(p)
    p.set_defaults(func=cmd_run)
