"""`mcplan synth`: write a synthetic climbing demonstration folder."""

from __future__ import annotations

import argparse

from mcplan.config import load_config
from mcplan.errors import ConfigError, InputError
from mcplan.synth.styles import DEFAULT_STYLE, STYLES


def _table(text: str):
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected L,B,H in metres, got '{text}'") from None
    if len(values) != 3 or min(values) <= 0:
        raise argparse.ArgumentTypeError(f"expected three positive numbers L,B,H, got '{text}'")
    return values


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, metavar="DIR", help="demo folder to write (an existing demo folder is replaced)")
    parser.add_argument("--seed", type=int, default=1, metavar="N", help="random seed (noise, gaps, transforms); default 1")
    parser.add_argument("--body-height", type=float, default=1.75, metavar="M", help="demonstrator height, m (default 1.75)")
    parser.add_argument("--table", type=_table, default=[0.8, 3.8, 0.65], metavar="L,B,H",
                        help="table depth,width,height in m (default 0.8,3.8,0.65)")
    parser.add_argument("--style", default=DEFAULT_STYLE, choices=sorted(STYLES),
                        help=f"how the demonstrator climbs (default {DEFAULT_STYLE}; see data/raw/README.md)")
    parser.add_argument("--real-skeleton", action="store_true",
                        help="contact points where a real body touches: knee joint 13 cm above the "
                             "surface when kneeling, feet resting 3 cm up, fists that roll")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="total length, s (default: the nominal 22.1 s; phases scale with it)")
    parser.add_argument("--rate-xsens", type=float, default=None, metavar="HZ", help="MVNX frame rate, Hz (default synth.rate_xsens_hz, 100)")
    parser.add_argument("--rate-optitrack", type=float, default=None, metavar="HZ", help="Motive frame rate, Hz (default synth.rate_optitrack_hz, 120)")
    parser.add_argument("--clock-offset", type=float, default=None, metavar="S",
                        help="OptiTrack start minus Xsens start, s (default synth.clock_offset_s)")
    parser.add_argument("--config", default=None, metavar="FILE", help="config file overriding config/defaults.yaml")
    parser.add_argument("--set", action="append", default=[], metavar="synth.KEY=VALUE",
                        help="override one parameter")


def params_from_args(args) -> dict:
    params = dict(load_config(args.config, args.set)["synth"])
    for key, value in (("duration_s", args.duration), ("rate_xsens_hz", args.rate_xsens),
                       ("rate_optitrack_hz", args.rate_optitrack), ("clock_offset_s", args.clock_offset)):
        if value is not None:
            params[key] = value
    if params["duration_s"] is not None and params["duration_s"] < 5.0:
        raise ConfigError(f"--duration {params['duration_s']} s is too short for nine stages (at least 5 s)")
    for key in ("rate_xsens_hz", "rate_optitrack_hz"):
        if not 10.0 <= float(params[key]) <= 1000.0:
            raise ConfigError(f"{key} = {params[key]} Hz is outside 10..1000 Hz")
    if args.table[0] < 0.45 or args.table[1] < 0.8 or not 0.3 <= args.table[2] <= 1.0:
        raise ConfigError(f"--table {','.join(f'{v:g}' for v in args.table)}: the climb needs a table at least "
                          "0.45 m deep and 0.8 m wide, 0.3..1.0 m high")
    if not 1.2 <= args.body_height <= 2.2:
        raise ConfigError(f"--body-height {args.body_height} m is outside 1.2..2.2 m")
    return params


def run(args) -> int:
    from mcplan.synth.generate import generate

    params = params_from_args(args)
    try:
        summary = generate(args.out, seed=args.seed, body_height=args.body_height, table=args.table,
                           params=params, style=args.style, real_skeleton=args.real_skeleton)
    except OSError as exc:
        raise InputError(f"cannot write the demo folder: {exc.strerror or exc}", file=args.out) from None
    print(f"wrote {args.out}: {summary['xsens_frames']} Xsens frames, {summary['optitrack_frames']} "
          f"OptiTrack frames, {summary['duration_s']:.2f} s, {len(summary['stages'])} stages, style {args.style}"
          f"{' (real skeleton)' if args.real_skeleton else ''}")
    return 0
