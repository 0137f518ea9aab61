"""The GeoCOM parts of the command line: ``rtsceres serve`` and ``rtsceres record --geocom``.

Scene files (``--scene``): JSON with targets and surfaces, `rtsceres.scene.scene_file` and
docs/scene-file.md; coordinates in the instrument's reference frame (m).

``serve --real-time``: the instrument's motors and EDM take the typical times of
`rtsceres.AxisDynamics.typical` and `rtsceres.MeasurementTiming`, paced by the wall clock.
"""

from __future__ import annotations

import os
import signal
import sys
import threading

__all__ = ["add_serve_parser", "add_record_options", "record_from_instrument", "load_scene"]


def load_scene(path: str):
    """The `rtsceres.Scene` of a scene JSON file (`rtsceres.scene.scene_file`)."""
    from rtsceres.scene.scene_file import load_scene as load

    return load(path)


def _terminate(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def _checked_out_dir(path):
    """--out-dir as given, refused at start when it is no writable directory (CAM_TakeImage would
    answer NA to every image)."""
    if path is None:
        return None
    if not os.path.isdir(path):
        what = "is a file" if os.path.exists(path) else "does not exist"
        raise ValueError(f"--out-dir {path}: {what}; CAM_TakeImage writes into an existing directory")
    if not os.access(path, os.W_OK | os.X_OK):
        raise ValueError(f"--out-dir {path}: not writable")
    return path


def _serve(args, instrument_of) -> int:
    import rtsceres
    from rtsceres.geocom.server import GeoComServer, parse_tcp_address

    if args.model:
        noise = instrument_of.noise(args)
        instrument = rtsceres.ModelRTS(rtsceres.load_model(args.model), noise=noise,
                                       name=os.path.basename(args.model))
    else:
        instrument = instrument_of.instrument(args)
    if args.positioning_tolerance is not None:
        from rtsceres.common.units import to_radians

        instrument = instrument.with_positioning_tolerance(to_radians(args.positioning_tolerance, args.angle_unit))
    if args.camera_out:
        from rtsceres.files.camera_export import save_camera_info

        try:
            camera = instrument.camera
        except ValueError:
            raise ValueError(f"--camera-out {args.camera_out}: the served instrument has no camera") from None
        save_camera_info(camera, args.camera_out, allow_skew=True, overwrite=args.overwrite)
        print(f"wrote the served camera to {args.camera_out} (rtsceres record --geocom ... --camera "
              f"{args.camera_out})", flush=True)
    if args.real_time:
        instrument = instrument.with_time(dynamics=rtsceres.AxisDynamics.typical(),
                                          timing=rtsceres.MeasurementTiming(), clock="real-time")
    from rtsceres.geocom.rpc_camera import check_samples

    samples = check_samples(args.image_samples)
    scene = load_scene(args.scene) if args.scene else None
    out_dir = _checked_out_dir(args.out_dir)
    options = dict(scene=scene, output_dir=out_dir, motorized=not args.no_motors, atr=not args.no_atr)
    if args.tcp:
        try:
            host, port = parse_tcp_address(args.tcp)
        except ValueError as error:
            raise ValueError(f"--tcp {error}") from None
        server = GeoComServer(instrument, host=host, port=port, **options)
    else:
        server = GeoComServer(instrument, serial=args.serial, **options)
    server.instrument.image_samples = samples
    if args.verbose:   # -v: one line per request on stderr, its reply code and why
        server.instrument.log = lambda line: print(line, file=sys.stderr, flush=True)
    from rtsceres.cli.view import attach_to_server

    try:
        close_extras = attach_to_server(server, args)   # --viewer, --log
    except BaseException:
        server.close()
        raise
    # SIGTERM ends the server like Ctrl-C (the serial link is removed), from before the
    # announcement on: a supervisor may stop it as soon as it has read that line.
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminate) if main_thread else None
    try:
        # Announced inside the try: a client may send Ctrl-C as soon as it has read this line.
        print(f"serving {server.instrument.name} at {server.address} (Ctrl-C stops)", flush=True)
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
        close_extras()
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    print(f"stopped after {server.instrument.requests} requests")
    return 0


def add_serve_parser(sub, add_instrument, instrument_of) -> None:
    """The ``serve`` subcommand; instrument_of has ``instrument(args)`` and ``noise(args)``. Only
    the options serve acts on: its own --angle-unit and --overwrite (no optimiser, no -v)."""
    from rtsceres.common.units import ANGLE_UNITS

    p = sub.add_parser("serve", help="serve a virtual instrument or a model over GeoCOM (TCP or serial)")
    sources = add_instrument(p)
    # One instrument source: --model excludes --preset / --seed / --instrument.
    sources.add_argument("--model", help="serve this model file (.json) instead of a virtual instrument")
    p.add_argument("--scene", help="scene file: targets to measure, surfaces CAM_TakeImage renders (JSON)")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--tcp", metavar="HOST:PORT", help="listen on TCP, e.g. 127.0.0.1:1212")
    where.add_argument("--serial", metavar="PATH", help="a pseudo-terminal linked at PATH (like /dev/ttyUSB0)")
    p.add_argument("--out-dir", help="directory CAM_TakeImage writes images to (default: kept in memory, the newest "
                                     "64; FTR downloads them either way)")
    p.add_argument("--image-samples", type=int, default=4, metavar="N",
                   help="rays per pixel of CAM_TakeImage, 1 .. 25 (default 4)")
    p.add_argument("--no-motors", action="store_true", help="serve a manual instrument (no AUT/MOT/AUS)")
    p.add_argument("--no-atr", action="store_true", help="serve a motorised instrument without ATR")
    p.add_argument("--real-time", action="store_true",
                   help="motors and EDM take a typical instrument's times, paced by the wall clock")
    p.add_argument("--positioning-tolerance", type=float, metavar="ANGLE",
                   help="the motors stop within this of a commanded position, in --angle-unit (default: 0.3 mgon "
                        "for a preset other than ideal with noise, 0 otherwise: exact)")
    p.add_argument("--camera-out", metavar="FILE",
                   help="write the served camera's full intrinsics (ROS camera_info .yaml, skew included) for "
                        "rtsceres record --geocom --camera FILE: GeoCOM's interior orientation has one focal length")
    p.add_argument("--angle-unit", choices=ANGLE_UNITS, default="rad",
                   help="unit of --positioning-tolerance and --noise-angle (rad); GeoCOM itself is in radians")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --camera-out file")
    p.add_argument("-v", "--verbose", action="store_true",
                   help="log every request on stderr: the procedure, its reply code and the reason of an error reply")
    from rtsceres.cli.view import add_serve_view_options

    add_serve_view_options(p)
    p.set_defaults(func=lambda args: _serve(args, instrument_of))


def add_record_options(p) -> None:
    p.add_argument("--geocom", metavar="ADDRESS",
                   help="record from a GeoCOM instrument: tcp://HOST:PORT or serial:/dev/ttyUSB0 (.csv only)")
    p.add_argument("--speed", type=int, default=115200, help="baud rate of a serial GeoCOM line (115200)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted --geocom recording")


def record_from_instrument(args) -> int:
    """``rtsceres record --geocom``: every protocol option of ``record`` applies
    (`rtsceres.cli.protocol`), ``--camera FILE`` goes to the driver; the virtual instrument's
    options are refused."""
    from rtsceres.calibration.recording_lock import RecordingLocked
    from rtsceres.cli.protocol import protocol_options, refuse
    from rtsceres.geocom.driver import GeoComConnectionLost, GeoComError, GeoComRTS
    from rtsceres.geocom.recorder import record_geocom

    if not args.out.endswith(".csv"):
        raise ValueError(f"{args.out}: a GeoCOM recording is written as it goes, to a .csv file")
    existed = os.path.exists(args.out)
    if existed and not (args.resume or args.overwrite):
        raise FileExistsError(f"{args.out} exists; pass --resume to continue it or --overwrite to replace it")
    refuse(args, geocom=True)
    options = protocol_options(args)
    camera = options.pop("camera", None)
    replacing = existed and args.overwrite and not args.resume
    kept = (f"{args.out} is as it was (the new recording is discarded); rerun to replace it" if replacing else
            f"{args.out} keeps every completed position; run the same command with --resume to continue")
    try:
        with GeoComRTS(args.geocom, speed=args.speed, camera=camera) as rts:
            print(f"recording from {rts.name} at {args.geocom} into {args.out}", flush=True)
            try:
                recording = record_geocom(rts, args.out, resume=args.resume, overwrite=args.overwrite, **options)
            except KeyboardInterrupt:
                print(f"\ninterrupted: {kept}", file=sys.stderr)
                return 130
    except GeoComConnectionLost as error:
        print(f"\nrtsceres: error: {error}; {kept}", file=sys.stderr)
        return 2
    except GeoComError as error:
        print(f"rtsceres: error: {error}", file=sys.stderr)
        return 2
    except RecordingLocked as error:
        print(f"rtsceres: error: {error}", file=sys.stderr)
        return 2
    except ConnectionError as error:
        print(f"rtsceres: error: {args.geocom}: {error} (is the instrument on and in GeoCOM mode?)", file=sys.stderr)
        return 2
    print(f"wrote {recording.n_positions} control positions from {args.geocom} to {args.out}")
    return 0
