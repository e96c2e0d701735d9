"""`mmr rfid`: the RFID locator's tools.

    mmr rfid calibrate POSITIONS.csv [--config etc/rfid_locator.toml] [--fit-beam-width] [--json FILE]
    mmr rfid example-csv OUT.csv [--config ...] [--seed N]
    mmr rfid locate READS.csv [--config ...] [--json FILE]
    mmr rfid publish READS.csv [--config ...] [--speed X] [--port N]

`calibrate` fits the path-loss parameters to reads of a tag at known positions (columns
x_m,y_m,antenna,rssi_dbm[,epc][,t], see docs/rfid.md), prints the fit and a `[path_loss]` table to paste
into the config. `example-csv` writes such a CSV from the forward model. `locate` runs the locator
offline on recorded reads (columns t,epc,antenna,rssi_dbm) and prints each window's estimate in the
robot frame; `publish` plays them on `<robot>/sensors/rfid/<reader.name>` for a running locator (the
driver pattern a real reader's adapter follows, see components/rfid_locator/sources.py).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from mmr.commands import non_negative_number, port_number

DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "etc" / "rfid_locator.toml"  # the project's


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("rfid", help="RFID locator tools: calibrate, locate, publish reads",
                                   description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="rfid_command", metavar="RFID_COMMAND")
    cal = sub.add_parser("calibrate", help="fit p0, exponent, noise, shadowing to reads at known positions")
    cal.add_argument("csv", type=Path, help="reads: x_m,y_m,antenna,rssi_dbm[,epc][,t] (robot frame)")
    cal.add_argument("--config", type=Path, default=DEFAULT_CONFIG,
                     help="the locator's config: antennas, starting values (default etc/rfid_locator.toml)")
    cal.add_argument("--fit-beam-width", action="store_true", help="also fit one beam width for all antennas")
    cal.add_argument("--json", metavar="FILE", help="also write the report as JSON ('-' for stdout only)")
    cal.set_defaults(handler=calibrate)
    ex = sub.add_parser("example-csv", help="write a calibration CSV synthesised by the forward model")
    config_help = "the locator's config (default etc/rfid_locator.toml)"
    ex.add_argument("out", type=Path, help="the CSV to write")
    ex.add_argument("--config", type=Path, default=DEFAULT_CONFIG,
                    help=config_help + ": the model's parameters")
    ex.add_argument("--seed", type=int, default=0, help="seed of the noise and shadowing draws (default 0)")
    ex.set_defaults(handler=example_csv)
    loc = sub.add_parser("locate", help="run the locator offline on recorded reads (robot frame)")
    loc.add_argument("csv", type=Path, help="reads: t,epc,antenna,rssi_dbm (e.g. the calibration example)")
    loc.add_argument("--config", type=Path, default=DEFAULT_CONFIG, help=config_help)
    loc.add_argument("--json", metavar="FILE", help="also write the estimates as JSON ('-' for stdout only)")
    loc.set_defaults(handler=locate)
    pub = sub.add_parser("publish", help="publish recorded reads on the reader's key (a driver)")
    pub.add_argument("csv", type=Path, help="reads: t,epc,antenna,rssi_dbm")
    pub.add_argument("--config", type=Path, default=DEFAULT_CONFIG,
                     help=config_help + ": the reader's key and the transport")
    pub.add_argument("--speed", type=non_negative_number, default=1.0,
                     help="x the reads' own clock; 0 = at once")
    pub.add_argument("--port", type=port_number,
                     help="the deployment's Zenoh hub port (default: the config's)")
    pub.add_argument("--wait", type=non_negative_number, default=10.0,
                     help="seconds to wait for a subscriber")
    pub.set_defaults(handler=publish)
    parser.set_defaults(handler=lambda args: (parser.print_help(), 2)[1])


def _config(config: Path):
    from components.rfid_locator.settings import RfidLocatorConfig
    from mmr.config import load

    return load(config, RfidLocatorConfig)


def _model(cfg: Any):
    """The reader's forward model of a loaded locator config."""
    from components.rfid_locator.model import ReaderModel

    return ReaderModel(cfg.reader.antennas, cfg.path_loss)


def calibrate(args: argparse.Namespace) -> int:
    from components.rfid_locator.calibration import CalibrationError, fit, read_csv
    from components.rfid_locator.model import ModelError
    from mmr.config import ConfigError

    try:
        cfg = _config(args.config)
        model = _model(cfg)
        report = fit(read_csv(args.csv, model.antenna_ids, cfg.window), model,
                     fit_beam_width=args.fit_beam_width)
    except (CalibrationError, ConfigError, ModelError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if args.json == "-":
        print(json.dumps(report.to_dict(), indent=2))
        return 0
    pl = report.path_loss
    print(f"{report.reads} reads in {report.groups} (position, antenna) groups; ranges "
          f"{report.range_m[0]:.2f}-{report.range_m[1]:.2f} m, bearings {report.bearing_deg[0]:.0f} to "
          f"{report.bearing_deg[1]:.0f} deg")
    print(f"p0_dbm       {pl.p0_dbm:8.2f} +- {report.p0_se:.2f} dBm at {pl.d0_m} m")
    print(f"exponent     {pl.exponent:8.3f} +- {report.exponent_se:.3f}")
    if report.beam_width is not None:
        print(f"beam_width   {report.beam_width:8.4f} +- {report.beam_width_se:.4f} rad")
    print(f"noise_db     {pl.noise_db:8.2f} dB (one read)")
    print(f"shadowing_db {pl.shadowing_db:8.2f} dB (per position and antenna)")
    print(f"residual rms {report.rms_db:8.2f} dB; per-antenna bias "
          + ", ".join(f"{a}: {b:+.2f} dB" for a, b in report.per_antenna_bias_db.items()))
    for w in report.warnings:
        print(f"warning: {w}")
    print("\n[path_loss]")
    for key in ("p0_dbm", "d0_m", "exponent", "noise_db", "shadowing_db", "sensitivity_dbm",
                "read_probability", "back_lobe_db", "min_range_m"):
        print(f"{key} = {getattr(pl, key)}")
    if args.json:
        return _write(args.json, json.dumps(report.to_dict(), indent=2) + "\n")
    return 0


def _write(path: str, text: str) -> int:
    """Writes a command's output file; 0, or 2 after saying why it could not."""
    try:
        Path(path).write_text(text, encoding="utf-8")
    except OSError as err:
        print(f"error: cannot write {path}: {err.strerror or err}", file=sys.stderr)
        return 2
    return 0


def example_csv(args: argparse.Namespace) -> int:
    import numpy as np

    from components.rfid_locator.calibration import synthesise, write_csv
    from components.rfid_locator.model import ModelError
    from mmr.config import ConfigError

    try:
        model = _model(_config(args.config))
    except (ConfigError, ModelError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    rows = synthesise(model, np.random.default_rng(args.seed))
    try:
        write_csv(rows, args.out)
    except OSError as err:
        print(f"error: cannot write {args.out}: {err.strerror or err}", file=sys.stderr)
        return 2
    print(f"wrote {len(rows)} reads to {args.out}")
    return 0


def locate(args: argparse.Namespace) -> int:
    import msgspec

    from components.rfid_locator.model import ModelError
    from components.rfid_locator.sources import CsvReadSource, SourceError
    from components.rfid_locator.worker import RfidWorker
    from mmr.config import ConfigError

    try:
        cfg = _config(args.config)
        cfg = msgspec.structs.replace(cfg, output=msgspec.structs.replace(
            cfg.output, frame="base_link", require_odometry=False))
        worker = RfidWorker(cfg)
        source = CsvReadSource(args.csv)
    except (ConfigError, ModelError, SourceError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    out = [m for msg in source.reads() for m in worker.on_reads(msg)] + worker.flush()
    rows = [{"t": o.t, "id": o.id, "x": o.pose[0], "y": o.pose[1], "x_err": o.pose_err[0],
             "y_err": o.pose_err[1]} for m in out for o in m.objects]
    report = {"estimates": rows, "counters": dict(worker.counts), "rejected": dict(worker.rejected),
              "unknown_epcs": worker.unknown_epcs}
    if args.json == "-":
        print(json.dumps(report, indent=2))
        return 0
    print(f"{'t (s)':>9} {'id':<12} {'x (m)':>7} {'y (m)':>7} {'+-x':>6} {'+-y':>6}   (robot frame)")
    for r in rows:
        print(f"{r['t']:9.2f} {r['id']:<12} {r['x']:7.2f} {r['y']:7.2f} {r['x_err']:6.2f} {r['y_err']:6.2f}")
    print(f"{worker.counts['reads_accepted']} of {worker.counts['reads']} reads used, "
          f"{len(rows)} estimates; rejected: {dict(worker.rejected) or 'none'}")
    if worker.unknown_epcs:
        print("unknown EPCs (not in [people]): " + ", ".join(sorted(worker.unknown_epcs)))
    if args.json:
        return _write(args.json, json.dumps(report, indent=2) + "\n")
    return 0



def _report_gap(stamp: float, seconds: float) -> None:
    """pump's on_gap: a long wait skipped (seconds > 0), or the reads' clock gone back (< 0)."""
    if seconds > 0:
        print(f"skipped a wait of {seconds:.3g} s before the reads at t={stamp:g}", file=sys.stderr)
    else:
        print(f"the reads' clock went back by {-seconds:.3g} s at t={stamp:g}: pacing restarts there",
              file=sys.stderr)


def publish(args: argparse.Namespace) -> int:

    from components.rfid_locator.sources import CsvReadSource, SourceError, pump
    from mmr import messages
    from mmr.config import ConfigError
    from mmr.transport import Transport, wait_for_subscribers, with_overrides

    try:
        cfg = _config(args.config)
        source = CsvReadSource(args.csv)
    except (ConfigError, SourceError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    transport = with_overrides(cfg.transport, port=args.port)  # --port was checked by its argparse type
    key = f"{cfg.component.robot}/sensors/rfid/{cfg.reader.name}"
    with Transport(transport, role="spoke") as tr:
        pub = tr.publisher(key)
        if wait_for_subscribers({key: pub}, args.wait):
            print(f"warning: nobody subscribes to {key} yet; publishing anyway", file=sys.stderr)
        n = pump(source, lambda m: pub.put(messages.encode(m)), speed=args.speed,
                 on_gap=_report_gap)
        tr.close(linger=0.2)  # the last samples leave
    print(f"published {n} read cycles on {key}")
    return 0
