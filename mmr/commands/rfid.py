"""`mmr rfid`: the RFID locator's tools.

    mmr rfid calibrate READS.csv [--config etc/rfid_locator.toml] [--fit-beam-width] [--json FILE]
    mmr rfid example-csv OUT.csv [--config ...] [--seed N]

`calibrate` fits the path-loss parameters to reads of a tag at known positions (the CSV's columns are
documented in `components/rfid_locator/calibration.py` and docs/rfid.md), prints the fit and a
`[path_loss]` table to paste into the config. `example-csv` writes such a CSV from the forward model.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

DEFAULT_CONFIG = Path("etc/rfid_locator.toml")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("rfid", help="RFID locator tools: calibrate the path-loss model",
                                   description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="rfid_command", metavar="RFID_COMMAND")
    cal = sub.add_parser("calibrate", help="fit p0, exponent, noise, shadowing to reads at known positions")
    cal.add_argument("csv", type=Path, help="reads: x_m,y_m,antenna,rssi_dbm[,epc][,t] (robot frame)")
    cal.add_argument("--config", type=Path, default=DEFAULT_CONFIG,
                     help="the locator's config: antennas and starting values (default %(default)s)")
    cal.add_argument("--fit-beam-width", action="store_true", help="also fit one beam width for all antennas")
    cal.add_argument("--json", metavar="FILE", help="also write the report as JSON ('-' for stdout only)")
    cal.set_defaults(handler=calibrate)
    ex = sub.add_parser("example-csv", help="write a calibration CSV synthesised by the forward model")
    ex.add_argument("out", type=Path)
    ex.add_argument("--config", type=Path, default=DEFAULT_CONFIG)
    ex.add_argument("--seed", type=int, default=0)
    ex.set_defaults(handler=example_csv)
    parser.set_defaults(handler=lambda args: (parser.print_help(), 2)[1])


def _model(config: Path):
    from components.rfid_locator.model import ReaderModel
    from components.rfid_locator.settings import RfidLocatorConfig
    from mmr.config import load

    cfg = load(config, RfidLocatorConfig)
    return ReaderModel(cfg.reader.antennas, cfg.path_loss)


def calibrate(args: argparse.Namespace) -> int:
    from components.rfid_locator.calibration import CalibrationError, fit, read_csv
    from components.rfid_locator.model import ModelError
    from mmr.config import ConfigError

    try:
        model = _model(args.config)
        report = fit(read_csv(args.csv, model.antenna_ids), model, fit_beam_width=args.fit_beam_width)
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
        Path(args.json).write_text(json.dumps(report.to_dict(), indent=2) + "\n", encoding="utf-8")
    return 0


def example_csv(args: argparse.Namespace) -> int:
    import numpy as np

    from components.rfid_locator.calibration import synthesise, write_csv
    from components.rfid_locator.model import ModelError
    from mmr.config import ConfigError

    try:
        model = _model(args.config)
    except (ConfigError, ModelError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    rows = synthesise(model, np.random.default_rng(args.seed))
    write_csv(rows, args.out)
    print(f"wrote {len(rows)} reads to {args.out}")
    return 0
